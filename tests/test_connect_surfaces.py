"""surface-connection (paper §2.1.1): band counts, watertightness, orientation, CLI."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.algorithms.surface_connection import connect_rings, surface_connection
from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.validate import failures

from conftest import DATA  # noqa: E402  (the session's generated sample data)


def circle(n, r=1.0, z=0.0, phase=0.0, sense=1):
    t = phase + sense * 2 * np.pi * np.arange(n) / n
    return np.c_[r * np.cos(t), r * np.sin(t), np.full(n, z)]


def _band_checks(band, n1, n2, reversed2):
    """Each ring edge once in the band, traversed opposite to the ring's own order
    (ring 2: opposite to its order when walked backward); interior edges twice, consistent."""
    assert band.shape == (n1 + n2, 3)
    info = topology.edge_info(band)
    assert not info.inconsistent.any()
    assert (info.counts <= 2).all()
    bhe = {tuple(e) for e in topology.boundary_halfedges(band, info).tolist()}
    ring1 = {((i + 1) % n1, i) for i in range(n1)}
    if reversed2:   # ring 2 given in its surface's order: the band runs against it
        ring2 = {(n1 + (i + 1) % n2, n1 + i) for i in range(n2)}
    else:           # ring 2 given co-rotating with ring 1: the band follows it
        ring2 = {(n1 + i, n1 + (i + 1) % n2) for i in range(n2)}
    assert bhe == ring1 | ring2


def test_coaxial_circles_12_and_120_give_132_triangles():
    # ring 1 as the top of a lower tube (clockwise from +z), ring 2 as the bottom
    # of an upper tube (counter-clockwise): orientations agree across the gap
    p1 = circle(12, 1.0, 0.0, sense=-1)
    p2 = circle(120, 1.3, 0.7)
    band = connect_rings(p1, p2)
    assert len(band) == 132
    _band_checks(band, 12, 120, reversed2=True)
    # no degenerate triangle, every triangle spans the gap
    pts = np.vstack([p1, p2])
    assert topology.triangle_areas(pts, band).min() > 1e-6
    per_tri_rings = (band >= 12).sum(1)
    assert set(per_tri_rings.tolist()) == {1, 2}
    # band normals all point outward from the axis (consistent with a tube's outward normals)
    n = topology.triangle_normals(pts, band)
    c = pts[band].mean(1)
    assert (np.einsum("ij,ij->i", n[:, :2], c[:, :2]) > 0).all()


def test_coaxial_circles_same_sense_walk_forward():
    p1 = circle(12)
    p2 = circle(120, 1.0, 2.0)
    band = connect_rings(p1, p2)
    assert len(band) == 132
    _band_checks(band, 12, 120, reversed2=False)


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 60), st.integers(3, 60), st.floats(0.05, 3.0), st.floats(0.3, 2.0),
       st.floats(0, 2 * np.pi), st.integers(0, 59))
def test_band_is_watertight_for_any_coaxial_pair(n1, n2, gap, r2, phase, roll):
    p1 = np.roll(circle(n1, 1.0, 0.0, sense=-1), roll % n1, axis=0)
    p2 = circle(n2, r2, gap, phase)
    band = connect_rings(p1, p2)
    _band_checks(band, n1, n2, reversed2=True)


def _tube(n_around=24, n_along=6, z0=0.0, z1=1.0, r=1.0):
    """Open tube, outward normals, boundary rings at z0 and z1."""
    t = 2 * np.pi * np.arange(n_around) / n_around
    z = np.linspace(z0, z1, n_along)
    P = np.array([[r * np.cos(a), r * np.sin(a), zz] for zz in z for a in t])
    tris = []
    for i in range(n_along - 1):
        for j in range(n_around):
            a, b = i * n_around + j, i * n_around + (j + 1) % n_around
            c, d = a + n_around, b + n_around
            tris += [(a, b, d), (a, d, c)]
    return Surface(P, np.array(tris))


def _cap(s: Surface, ring) -> Surface:
    """Close one ring of s by a fan around its centroid."""
    v = ring.vertices
    c = len(s.points)
    P = np.vstack([s.points, ring.points.mean(0)])
    fan = np.c_[v[1:].tolist() + [v[0]], v, np.full(len(v), c)]
    tags = None if s.tags is None else np.concatenate([s.tags, np.full(len(v), 9)])
    return Surface(P, np.vstack([s.triangles, fan]), tags)


def test_two_capped_tubes_connect_into_a_closed_manifold_surface():
    lower = _tube(24, 5, 0, 1, 1.0)
    upper = _tube(40, 5, 1.6, 3, 1.2)
    # cap the far ends so that the result is closed
    lower = _cap(lower, min(extract_rings(lower), key=lambda r: r.centroid[2]))
    upper = _cap(upper, max(extract_rings(upper), key=lambda r: r.centroid[2]))
    r1, r2 = extract_rings(lower)[0], extract_rings(upper)[0]
    out = surface_connection(lower, r1, upper, r2, band_tag=7)
    assert out.n_points == lower.n_points + upper.n_points
    assert (out.tags == 7).sum() == 24 + 40
    assert failures(out, ["closed", "manifold", "oriented", "outward", "no_self_intersections",
                          "no_degenerate", "no_coincident_vertices"]) == []
    assert topology.signed_volume(out.points, out.triangles) > 0
    assert set(np.unique(out.tags)) == {1, 2, 7}   # untagged inputs: 1 and 2
    assert (out.tags[: lower.n_cells] == 1).all() and (out.tags[-upper.n_cells:] == 2).all()


def test_flipped_second_surface_is_reoriented():
    lower = _tube(24, 5, 0, 1, 1.0)
    upper = _tube(30, 5, 1.5, 3, 1.0)
    upper = Surface(upper.points, upper.triangles[:, [0, 2, 1]])
    r1 = max(extract_rings(lower), key=lambda r: r.centroid[2])
    r2 = min(extract_rings(upper), key=lambda r: r.centroid[2])
    notes = []
    out = surface_connection(lower, r1, upper, r2, band_tag=3, flipped=notes)
    assert notes
    assert failures(out, ["manifold", "oriented", "no_self_intersections"]) == []
    assert len(topology.boundary_loops(out.triangles)) == 2


def test_lv_and_atrium_samples_connect(tmp_path):
    from cardiomesh_cli.cli import main

    lv, at = DATA / "lv_open_for_atrium.vtp", DATA / "atrium_open.vtp"
    out = tmp_path / "la_lv.vtp"
    rc = main(["connect", "surfaces", str(lv), str(at), "-o", str(out), "--tag", "5"])
    assert rc == 0
    s = read_mesh(out)
    a, b = read_mesh(lv), read_mesh(at)
    assert s.n_points == a.n_points + b.n_points   # ring points shared, nothing duplicated
    assert (s.tags == 5).sum() == 24 + 32
    nb_in = len(extract_rings(a)) + len(extract_rings(b))
    assert len(extract_rings(s)) == nb_in - 2       # one boundary less per input
    assert failures(s, ["manifold", "oriented", "no_self_intersections", "no_degenerate"]) == []
    assert topology.triangle_components(s.n_points, s.triangles)[0] == 1
    # tags of the inputs kept
    assert set(np.unique(s.tags)) == set(np.unique(a.tags)) | set(np.unique(b.tags)) | {5}


def test_cli_ring_selection_and_errors(tmp_path, capsys):
    from cardiomesh_cli.cli import main

    lv, at = DATA / "lv_open_for_atrium.vtp", DATA / "atrium_open.vtp"
    out = tmp_path / "o.vtp"
    assert main(["connect", "surfaces", str(lv), str(at), "-o", str(out), "--ring1", "R1",
                 "--ring2", "near:-9,0,1"]) == 0
    out2 = tmp_path / "o2.vtp"
    assert main(["connect", "surfaces", str(lv), str(at), "-o", str(out2), "--ring1", "R7"]) == 2
    assert not out2.exists()
    assert "unknown ring" in capsys.readouterr().err
    closed = DATA / "lv_ellipsoid_endo_closed.vtp"
    assert main(["connect", "surfaces", str(closed), str(at), "-o", str(out2)]) == 2
    assert not out2.exists()
    assert "closed" in capsys.readouterr().err


def test_cli_refuses_self_intersecting_result(tmp_path, capsys):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh

    # surface 1 = a tube plus a plate lying across the gap: the band must cut the plate
    lower = _tube(24, 5, 0, 1, 1.0)
    plate = Surface(np.array([[-3, -3, 1.3], [3, -3, 1.3], [3, 3, 1.3], [-3, 3, 1.3]], float),
                    np.array([[0, 1, 2], [0, 2, 3]]))
    lower = Surface(np.vstack([lower.points, plate.points]),
                    np.vstack([lower.triangles, plate.triangles + lower.n_points]))
    upper = _tube(24, 5, 1.6, 3, 1.0)
    f1, f2 = tmp_path / "a.vtp", tmp_path / "b.vtp"
    write_mesh(lower, f1)
    write_mesh(upper, f2)
    out = tmp_path / "o.vtp"
    rc = main(["connect", "surfaces", str(f1), str(f2), "-o", str(out), "--ring1", "near:0,0,1",
               "--ring2", "near:0,0,1.6"])
    assert rc == 2
    assert not out.exists()
    assert "not written" in capsys.readouterr().err


def test_sample_lv_open_and_atrium_open_connect():
    from cardiomesh_cli.samples import generate

    lv, at = generate("lv-open"), generate("atrium-open")
    r1, r2 = extract_rings(lv), extract_rings(at)
    from cardiomesh_cli.algorithms.surface_connection import select_ring_pair

    a, b = select_ring_pair(r1, r2, None, None)
    out = surface_connection(lv, a, at, b)
    assert (out.tags == 3).sum() == a.n_points + b.n_points      # default band tag: max + 1
    assert len(extract_rings(out)) == len(r1) + len(r2) - 2
    assert failures(out, ["manifold", "oriented", "no_self_intersections", "no_degenerate"]) == []


# ------------------------------------------------------------------ jagged (segmentation) rings


@pytest.fixture(scope="module")
def staircased_lv_and_root():
    """left-heart's first connection on raw segmentation-like input (voxel 0.7 mm):
    the LV orifice and the aortic root's ring are voxel staircases."""
    from cardiomesh_cli.algorithms.transform import transform_mesh
    from cardiomesh_cli.samples import generate

    lv = generate("lv-open", staircase=0.7, r_short=10, r_long=22, size=1.5)
    tube = generate("tube", staircase=0.7, radius=3, length=15, size=1.0)
    ar = transform_mesh(tube, align_ring="near:0,0,0", to=((-7, 0, 5), (-0.9063, 0, 0.4226)))
    return lv, (ar[0] if isinstance(ar, tuple) else ar)


def test_jagged_rings_are_trimmed_along_a_smooth_curve_before_the_band(staircased_lv_and_root):
    """The band between the jagged rings, built as they are, folds over itself; the
    rings regularised first (the surfaces cut exactly along the fitted smooth rim
    curve), the §2.1.1 band between them is a valid surface."""
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces, select_ring_pair

    lv, ar = staircased_lv_and_root
    checks = ["manifold", "oriented", "no_self_intersections", "no_degenerate"]
    raw, _, _ = connect_surfaces(lv, ar, None, "near:-7,0,5", 3, regularise=False)
    assert any("self-intersecting" in f for f in failures(raw, checks))   # the failure this fixes
    notes = []
    out, r1, r2 = connect_surfaces(lv, ar, None, "near:-7,0,5", 3, notes)
    assert failures(out, checks) == []
    assert sum("jagged" in n for n in notes) == 2
    # the band is the paper's: n1 + n2 triangles between the regularised rings
    assert (out.tags == 3).sum() == r1.n_points + r2.n_points
    assert len(extract_rings(out)) == len(extract_rings(lv)) + len(extract_rings(ar)) - 2
    # the new rims are smooth and lie within the old jagged rim's band: little area goes
    a = topology.triangle_areas
    old1, old2 = select_ring_pair(extract_rings(lv), extract_rings(ar), None, "near:-7,0,5")
    assert r1.perimeter < old1.perimeter and r2.perimeter < old2.perimeter   # the zigzag is gone
    kept = a(out.points, out.triangles)[out.tags != 3].sum()
    before = a(lv.points, lv.triangles).sum() + a(ar.points, ar.triangles).sum()
    assert 0.97 * before < kept <= before


def test_smooth_rings_are_used_as_they_are():
    """Clean rings are not jagged: connect_surfaces gives exactly surface_connection's result."""
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces, select_ring_pair
    from cardiomesh_cli.samples import generate

    lv, at = generate("lv-open"), generate("atrium-open")
    notes = []
    out, r1, r2 = connect_surfaces(lv, at, None, None, None, notes)
    a, b = select_ring_pair(extract_rings(lv), extract_rings(at), None, None)
    ref = surface_connection(lv, a, at, b)
    assert not any("jagged" in n for n in notes)
    assert np.array_equal(out.points, ref.points) and np.array_equal(out.triangles, ref.triangles)


def test_trim_ring_keeps_topology_and_leaves_smooth_ring_alone():
    from cardiomesh_cli.kernels.ring_trim import trim_ring
    from cardiomesh_cli.samples import generate

    clean = generate("tube", radius=3, length=15, size=1.0)
    r = extract_rings(clean)[0]
    same, fit, trimmed = trim_ring(clean, r.vertices)
    assert not trimmed and same is clean and fit.jaggedness < 1e-9
    st = generate("tube", staircase=0.7, radius=3, length=15, size=1.0)
    for r in extract_rings(st):   # both ends
        out, fit, trimmed = trim_ring(st, r.vertices)
        assert trimmed and fit.jaggedness > 0.3
        assert len(extract_rings(out)) == 2
        assert failures(out, ["manifold", "oriented", "no_degenerate"]) == []
        new = min(extract_rings(out), key=lambda q: np.linalg.norm(q.centroid - r.centroid))
        assert new.perimeter < r.perimeter   # the staircase's zigzag is gone


def test_smooth_crescent_ring_is_not_jagged():
    """A smooth, non-planar ring that is not star-shaped round its centroid (a 'C', as an
    RV orifice can be) is fitted over its arc length: no false 'jagged', no trim."""
    from cardiomesh_cli.kernels.ring_trim import fit_ring, trim_ring

    def c_shape(n):
        # outer arc r=10 over ±135°, round end, inner arc r=6 back, round end (arc-length sampled)
        a = np.radians(135)
        pts = []
        for th in np.linspace(-a, a, n, endpoint=False):
            pts.append((10 * np.cos(th), 10 * np.sin(th)))
        for ph in np.linspace(0, np.pi, n // 4, endpoint=False):
            c = 8 * np.array([np.cos(a), np.sin(a)])
            pts.append(tuple(c + 2 * np.array([np.cos(a + ph), np.sin(a + ph)])))
        for th in np.linspace(a, -a, n, endpoint=False):
            pts.append((6 * np.cos(th), 6 * np.sin(th)))
        for ph in np.linspace(0, np.pi, n // 4, endpoint=False):
            c = 8 * np.array([np.cos(-a), np.sin(-a)])
            pts.append(tuple(c + 2 * np.array([np.cos(-a + np.pi + ph), np.sin(-a + np.pi + ph)])))
        return np.array(pts)

    xy = c_shape(60)
    seg = np.linalg.norm(np.roll(xy, -1, 0) - xy, axis=1)
    t = np.concatenate([[0], np.cumsum(seg)[:-1]]) / seg.sum()
    z = 0.8 * np.sin(2 * np.pi * t) + 0.5 * np.cos(4 * np.pi * t)       # a smooth saddle-like rim
    top, bottom = np.c_[xy, z], np.c_[xy, z - 4.0]
    band = connect_rings(top, bottom, reverse2=False)
    s = Surface(np.vstack([top, bottom]), band)
    ring = max(extract_rings(s), key=lambda r: r.centroid[2])
    fit = fit_ring(s, ring.vertices)
    assert fit.jaggedness < 1e-3 * fit.median_edge
    same, _, trimmed = trim_ring(s, ring.vertices)
    assert not trimmed and same is s
