"""harmonic-connection (paper §2.1.3): ring on Γ_REF, boundary conditions really imposed, CLI."""

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.kernels.distance import point_ring_distance
from cardiomesh_cli.algorithms.harmonic_connection import harmonic_connection
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.validate import failures

from conftest import DATA  # noqa: E402  (the session's generated sample data)
OK = ["manifold", "oriented", "no_self_intersections", "no_degenerate", "no_coincident_vertices"]


@pytest.fixture(scope="module")
def ref():
    return read_mesh(DATA / "lv_open_for_atrium.vtp")


@pytest.fixture(scope="module")
def template():
    return read_mesh(DATA / "atrium_open.vtp")


def _rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def _moved(s, deg=35.0, shift=(-8.0, 5.0, 3.0), bump=0.8):
    """A known smooth deformation, then a known rigid motion."""
    s = s.copy()
    P = s.points
    c = P.mean(0)
    P = P + bump * np.c_[np.sin(P[:, 1] / 5), np.cos(P[:, 2] / 6), 0.5 * np.sin(P[:, 0] / 4)]
    s.points = (P - c) @ _rot_z(deg).T + c + np.asarray(shift)
    return s


def _same_triangles(a: Surface, b: Surface, mask_a, mask_b) -> bool:
    A = a.points[a.triangles[mask_a]]
    B = b.points[b.triangles[mask_b]]
    return A.shape == B.shape and np.array_equal(A, B)


@pytest.mark.parametrize("registration,glob", [("icp", True), ("centers", False)])
def test_template_lands_on_the_reference_ring(ref, template, registration, glob):
    moved = _moved(template)
    rep = {}
    out = harmonic_connection(moved, ref, registration=registration, global_registration=glob, size=1.0,
                              report=rep)
    g_ref = extract_rings(ref)[0]
    deformed = rep["deformed"]
    d, _ = point_ring_distance(deformed.points[rep["ring_in_vertices"]], g_ref.points)
    assert d.max() <= 1e-6 * ref.diagonal()
    assert failures(out, ["closed", *OK]) == []
    assert topology.signed_volume(out.points, out.triangles) > 0       # outward, like the inputs
    assert sorted(np.unique(out.tags).tolist()) == [1, 2, 3]
    assert quality.triangle_quality(out.points, out.triangles).min() > 0.3
    # the reference comes out bit-identical
    assert _same_triangles(ref, out, np.ones(ref.n_cells, bool), np.arange(out.n_cells) < ref.n_cells)
    # the deformed template is on the far side of the reference's base plane
    assert np.median(out.points[np.unique(out.triangles[out.tags == 2])][:, 0]) < -6


def test_dirichlet_values_imposed_and_fixed_tags_do_not_move(ref, template):
    s = template.copy()
    c = s.points[s.triangles].mean(1)
    s.tags = np.where(c[:, 0] < -20, 9, s.tags).astype(np.int32)   # the dome far from the ring
    assert (s.tags == 9).sum() > 20
    s.points = s.points + [-1.0, 0.5, 0.0]        # rigid offset, corrected only by the deformation
    rep = {}
    out = harmonic_connection(s, ref, registration="none", fixed_tags=[9], size=1.0, report=rep)
    phi = rep["phi"]
    ring = rep["ring_in_vertices"]
    g_ref = extract_rings(ref)[0]
    d, closest = point_ring_distance(s.points[ring], g_ref.points)
    assert np.allclose(phi[ring], rep["deformed"].points[ring] - s.points[ring], atol=0)
    assert np.abs(phi[ring]).max() > 0.5                 # the ring condition is there (vmtk loses it)
    fixed_v = np.unique(s.triangles[s.tags == 9])
    assert np.all(phi[fixed_v] == 0)                    # exactly zero, not approximately
    free = np.setdiff1d(np.arange(s.n_points), np.concatenate([fixed_v, ring]))
    assert (np.linalg.norm(phi[free], axis=1) > 1e-3).mean() > 0.5   # the interior does deform
    # fixed triangles bit-identical in the output
    assert _same_triangles(s, out, s.tags == 9, out.tags == 9)
    assert failures(out, ["closed", *OK]) == []


def _tube_x(x0, x1, r, n_around=28, n_along=12):
    t = 2 * np.pi * np.arange(n_around) / n_around
    xs = np.linspace(x0, x1, n_along)
    P = np.array([[x, r * np.cos(a), r * np.sin(a)] for x in xs for a in t])
    tris = []
    for i in range(n_along - 1):
        for j in range(n_around):
            a, b = i * n_around + j, i * n_around + (j + 1) % n_around
            tris += [(a, d, b) for d in [a + n_around]] + [(b, a + n_around, b + n_around)]
    s = Surface(P, np.array(tris), np.full(len(tris), 4))
    return s


def test_free_ring_moves_fixed_ring_stays(ref):
    tube = _tube_x(-8.5, -30.0, 7.0)
    tube.points[:, 1] += 0.7
    rings = extract_rings(tube)
    far = min(rings, key=lambda r: r.centroid[0])
    assert len(rings) == 2
    rep = {}
    harmonic_connection(tube, ref, registration="none", size=1.0, ring_in=f"near:-8.5,0,0", report=rep)
    assert np.abs(rep["phi"][far.vertices]).max() > 0.1          # Neumann: the free ring follows
    rep2 = {}
    out = harmonic_connection(tube, ref, registration="none", size=1.0, ring_in="near:-8.5,0,0",
                              fixed_rings=[far.label], report=rep2)
    assert np.all(rep2["phi"][far.vertices] == 0)
    ring_pts = {tuple(p) for p in far.points.tolist()}
    out_rings = extract_rings(out)
    assert len(out_rings) == 1
    assert {tuple(p) for p in out_rings[0].points.tolist()} == ring_pts
    assert failures(out, OK) == []


def test_cli(tmp_path, capsys, ref, template):
    from cardiomesh_cli.cli import main

    moved = _moved(template, deg=20)
    fin = tmp_path / "in.vtp"
    write_mesh(moved, fin)
    fref = DATA / "lv_open_for_atrium.vtp"
    out = tmp_path / "out.vtp"
    assert main(["connect", "harmonic", str(fin), str(fref), "-o", str(out), "--registration", "icp",
                 "--size", "1", "--remesh-deformed", "--tag", "8"]) == 0
    s = read_mesh(out)
    assert failures(s, ["closed", *OK]) == []
    assert 8 in set(np.unique(s.tags).tolist())
    assert quality.triangle_quality(s.points, s.triangles).min() > 0.3
    bad = tmp_path / "bad.vtp"
    base = ["connect", "harmonic", str(fin), str(fref), "-o", str(bad), "--size", "1"]
    assert main(base + ["--ring-in", "R5"]) == 2
    assert "unknown ring" in capsys.readouterr().err
    assert main(base + ["--fixed-tags", "77"]) == 2
    assert "77" in capsys.readouterr().err
    assert main(["connect", "harmonic", str(DATA / "lv_ellipsoid_endo_closed.vtp"), str(fref), "-o", str(bad),
                 "--size", "1"]) == 2
    assert "closed" in capsys.readouterr().err
    assert main(base + ["--size", "-1"]) == 2
    assert not bad.exists()


def test_band_graded_from_a_finer_input(ref, template):
    """h ≈ 2.6× the input's edges: the seam and band remeshes grade from the frozen
    fine triangles (MMG hgradreq = 1.3) instead of leaving slivers (0.42 before)."""
    out = harmonic_connection(_moved(template), ref, registration="icp", size=3.0)
    assert failures(out, ["closed", *OK]) == []
    assert quality.triangle_quality(out.points, out.triangles).min() > 0.5
