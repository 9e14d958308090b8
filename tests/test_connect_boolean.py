"""boolean-connection (paper §2.1.2): difference/union/intersection, several curves, rejections."""

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.algorithms.boolean_connection import boolean_connection
from cardiomesh_cli.errors import InputError
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.validate import failures

from conftest import DATA  # noqa: E402  (the session's generated sample data)
CLOSED_OK = ["closed", "manifold", "oriented", "outward", "no_self_intersections", "no_degenerate",
             "no_coincident_vertices"]


@pytest.fixture(scope="module")
def pair():
    from cardiomesh_cli.samples import generate

    return generate("lv-epi"), generate("lv-endo")


def _vol(s):
    return topology.signed_volume(s.points, s.triangles)


def _inside_volume(s_in, s_out, n=60000, seed=0):
    """Monte-Carlo volume of s_in ∩ s_out (winding numbers), for cross-checks."""
    import igl

    rng = np.random.default_rng(seed)
    lo = np.minimum(s_in.points.min(0), s_out.points.min(0))
    hi = np.maximum(s_in.points.max(0), s_out.points.max(0))
    Q = lo + rng.random((n, 3)) * (hi - lo)
    w1 = igl.fast_winding_number(s_in.points, s_in.triangles, Q) > 0.5
    w2 = igl.fast_winding_number(s_out.points, s_out.triangles, Q) > 0.5
    return float((w1 & w2).mean() * np.prod(hi - lo))


def test_difference_epi_minus_endo_gives_the_wall(pair):
    epi, endo = pair
    rep = {}
    out = boolean_connection(epi, endo, "difference", 1.0, 1.0, report=rep)
    assert failures(out, CLOSED_OK) == []
    assert sorted(np.unique(out.tags).tolist()) == [1, 2, 3]   # epi, endo, annulus ring
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    assert topology.triangle_components(out.n_points, out.triangles)[0] == 1
    assert len(rep["ring_pairs"]) == 1
    # volume = epi − (endo ∩ epi), up to the ε-gap smoothing and remeshing
    wall = _vol(epi) - _inside_volume(endo, epi)
    assert abs(_vol(out) - wall) / wall < 0.03
    # the endo part faces the cavity: its normals point towards the long axis
    n = topology.triangle_normals(out.points, out.triangles)
    c = out.points[out.triangles].mean(1)
    endo_part = out.tags == 2
    radial = np.einsum("ij,ij->i", n[endo_part][:, 1:], c[endo_part][:, 1:])
    assert (radial < 0).mean() > 0.95
    # the annulus lies at the base (x ≈ −6) between endo and epi radii
    ring = out.points[np.unique(out.triangles[out.tags == 3])]
    assert np.abs(ring[:, 0] + 6).max() < 1.5


def test_union_and_intersection(pair):
    epi, endo = pair
    u = boolean_connection(epi, endo, "union", 0.8, 1.0)
    i = boolean_connection(epi, endo, "intersection", 0.8, 1.0)
    for s in (u, i):
        assert failures(s, CLOSED_OK) == []
        assert sorted(np.unique(s.tags).tolist()) == [1, 2, 3]
        assert quality.triangle_quality(s.points, s.triangles).min() >= 0.3
    both = _inside_volume(endo, epi)
    assert abs(_vol(i) - both) / both < 0.05
    union = _vol(epi) + _vol(endo) - both
    assert abs(_vol(u) - union) / union < 0.03


def _sphere(r, h):
    from cardiomesh_cli.samples import cubed_sphere

    P, T = cubed_sphere(r, h)
    return Surface(P, T, np.full(len(T), 7))


def _capsule_x(r, half, h):
    """Closed tube along x with flat ends (MMG-remeshed), outward."""
    from cardiomesh_cli.algorithms.remeshing import remesh_surface

    s = _sphere(1.0, 0.15)
    P = s.points.copy()
    P[:, 0] = np.clip(P[:, 0] * 3, -1, 1) * half   # squash the sphere ends into flat caps
    n = np.linalg.norm(P[:, 1:], axis=1, keepdims=True)
    side = np.abs(P[:, 0]) < half - 1e-9
    P[side, 1:] = P[side, 1:] / np.maximum(n[side], 1e-12) * r
    P[~side, 1:] = P[~side, 1:] * r
    return remesh_surface(Surface(P, s.triangles, np.full(s.n_cells, 8)), h)


def test_two_intersection_curves_a_tunnel_through_a_sphere():
    ball = _sphere(10.0, 1.0)
    rod = _capsule_x(3.0, 15.0, 1.0)
    assert failures(rod, CLOSED_OK) == []
    rep = {}
    out = boolean_connection(ball, rod, "difference", 0.8, 1.0, report=rep)
    assert len(rep["ring_pairs"]) == 2
    assert sorted(np.unique(out.tags).tolist()) == [1, 2, 3, 4]
    assert failures(out, CLOSED_OK) == []
    # genus 1: Euler characteristic 0
    e = len(topology.edge_info(out.triangles).edges)
    assert out.n_points - e + out.n_cells == 0
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3


def test_clip_only_and_band_only(pair):
    epi, endo = pair
    a = boolean_connection(epi, endo, "difference", 1.0, 1.0, clip_only=2, remesh_band_only=True)
    assert failures(a, CLOSED_OK) == []
    # far from the base the epicardium keeps its own triangles with --remesh-band-only
    far0 = epi.points[epi.points[:, 0] > 5]
    far1 = a.points[a.points[:, 0] > 5]
    assert {tuple(p) for p in far0.tolist()} <= {tuple(p) for p in far1.tolist()}


def test_coplanar_caps_exit_2_explaining(tmp_path, capsys):
    from cardiomesh_cli.cli import main

    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    # an endocardium closed in the epicardium's base plane (x = -6): the caps are coplanar
    endo = tmp_path / "endo_coplanar.vtp"
    write_mesh(generate("lv-epi", r_epi_short=8, r_epi_long=20, r_endo_short=7, r_endo_long=19), endo)
    out = tmp_path / "o.vtp"
    rc = main(["connect", "boolean", str(DATA / "lv_ellipsoid_epi_closed.vtp"),
               str(endo), "--op", "difference",
               "--clip-distance", "1", "--size", "1", "-o", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "coplanar" in err and "lv_ellipsoid_epi_closed.vtp" in err
    assert not out.exists()


def test_cli_difference_and_rejections(tmp_path, capsys, pair):
    from cardiomesh_cli.cli import main

    epi, endo = pair
    f1, f2 = tmp_path / "epi.vtp", tmp_path / "endo.vtp"
    write_mesh(epi, f1)
    write_mesh(endo, f2)
    out = tmp_path / "wall.vtp"
    assert main(["connect", "boolean", str(f1), str(f2), "--op", "difference", "--clip-distance", "1",
                 "--size", "1", "-o", str(out)]) == 0
    w = read_mesh(out)
    assert failures(w, CLOSED_OK) == [] and sorted(np.unique(w.tags).tolist()) == [1, 2, 3]
    assert "input_tag" in w.cell_data
    bad = tmp_path / "bad.vtp"
    args = ["--clip-distance", "1", "--size", "1", "-o", str(bad)]
    # open input
    assert main(["connect", "boolean", str(f1), str(DATA / "lv_ellipsoid_endo_open.vtp"), *args]) == 2
    assert "lv_ellipsoid_endo_open.vtp" in capsys.readouterr().err
    # inward input
    assert main(["connect", "boolean", str(DATA / "bad" / "inward_normals.vtp"), str(f2), *args]) == 2
    assert "inward_normals.vtp" in capsys.readouterr().err
    # not intersecting: endo moved far away
    far = endo.copy()
    far.points = far.points + [100, 0, 0]
    f3 = tmp_path / "far.vtp"
    write_mesh(far, f3)
    assert main(["connect", "boolean", str(f1), str(f3), *args]) == 2
    assert "do not intersect" in capsys.readouterr().err
    assert main(["connect", "boolean", str(f1), str(f2), "--clip-only", "3", *args]) == 2
    assert not bad.exists()


def test_unknown_op_function_level(pair):
    with pytest.raises(InputError):
        boolean_connection(pair[0], pair[1], "xor", 1.0, 1.0)


@pytest.mark.parametrize("voxel", [None, 1.0])
def test_band_remesh_keeps_edges_in_range(voxel, monkeypatch):
    """The LV wall as epi − endo at size 2 (smooth pair and staircased on 1 mm voxels): the
    connecting band, a half-tube of ~2 mm radius round the rim, is remeshed with a Hausdorff
    distance of 0.3 × size (``BAND_HAUSDORFF``): >= 99 % of all edges in [h/2, 2h] (measured
    99.93 / 99.96 %), valid, worst >= 0.7; with MMG's default 0.1 × size the band's chords stay
    short (97.5 / 89.4 %; the smooth pair's 99.6 % since the remesher collapses the short edges
    MMG leaves: the comparison is made without that)."""
    from cardiomesh_cli.algorithms import boolean_connection as bc
    from cardiomesh_cli.samples import generate

    kw = {} if voxel is None else {"staircase": voxel}
    epi, endo = generate("lv-epi", **kw), generate("lv-endo", **kw)

    def in_range(m, h=2.0):
        L = quality.edge_lengths(m.points, m.triangles)
        return float(np.mean((L >= h / 2) & (L <= 2 * h)))

    out = boolean_connection(epi, endo, "difference", 2.0, 2.0)
    assert failures(out, ["closed", "manifold", "outward", "no_self_intersections"]) == []
    assert in_range(out) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.7
    from cardiomesh_cli.algorithms import remeshing

    monkeypatch.setattr(bc, "BAND_HAUSDORFF", 0.1)
    monkeypatch.setattr(remeshing, "SMOOTH_SHORT_COLLAPSE", 0.0)
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)
    assert in_range(boolean_connection(epi, endo, "difference", 2.0, 2.0)) < 0.98
