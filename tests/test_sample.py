"""cardiomesh sample: the parametric geometries are valid, tagged, close to the
analytic shapes, deterministic, and the command behaves (exit codes, no output on
failure)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli import samples
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.errors import InputError
from cardiomesh_cli.kernels.intersect import surfaces_intersect
from cardiomesh_cli.kernels.quality import triangle_quality
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.validate import failures

from conftest import DATA  # noqa: E402  (the session's generated sample data)

EXPECTED = {  # name: (closed, tags, number of boundary rings)
    "lv-wall": (True, {5, 6, 7}, 0),
    "lv-endo": (True, {6, 101}, 0),
    "lv-epi": (True, {7, 102}, 0),
    "lv-open": (False, {1}, 1),
    "atrium-open": (False, {2}, 1),
    "biv-wall": (True, {1, 2, 3, 4}, 0),
    "tube": (False, {1}, 2),
    "shell": (True, {1, 2}, 0),
    "lv-endo-open": (False, {6}, 1),
    "biv-epi": (True, {1, 102}, 0),
    "biv-lv-endo": (True, {3, 103}, 0),
    "biv-rv-endo": (True, {4, 104}, 0),
}
#: the parametric samples checked by their own tests below: volume meshes, and the
#: heart (overlapping structures, so it fails the self-intersection check on purpose)
VOLUMES = {"lv-tets": ({8}, {5, 6, 7}), "biv-tets": ({100}, {1, 2, 3, 4})}
OVERLAPPING = {"heart"}
#: segmentation-like samples (tests/test_sample_segmentation.py checks them, defects included)
SEGMENTATION = {
    "seg-lv-cavity": (True, {1, 10, 11}, 0),
    "seg-heart": (True, {1, 2, 3, 4, 5}, 0),
    "seg-lv-defects": (False, {1, 10, 11}, 2),
    "seg-lv-nonmanifold": (True, {1, 10, 11}, 0),
}


@functools.lru_cache(maxsize=None)
def default(name):
    return samples.generate(name)


def areas(s):
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


def revolution_area(a_long, r_short, x0, x1, n=20001):
    """Area of the spheroid x²/a² + (y²+z²)/b² = 1 between x0 and x1 (numerically)."""
    t0, t1 = np.arccos(np.clip(x1 / a_long, -1, 1)), np.arccos(np.clip(x0 / a_long, -1, 1))
    t = np.linspace(t0, t1, n)  # x = a cos t, r = b sin t
    f = 2 * np.pi * r_short * np.sin(t) * np.hypot(a_long * np.sin(t), r_short * np.cos(t))
    return float(np.trapezoid(f, t) if hasattr(np, "trapezoid") else np.trapz(f, t))


def ring_radius(a_long, r_short, x):
    return r_short * np.sqrt(1 - (x / a_long) ** 2)


def test_registry_matches_expectations():
    parametric = {n for n, smp in samples.SAMPLES.items() if smp.group == "parametric"}
    assert parametric == set(EXPECTED) | set(VOLUMES) | OVERLAPPING
    for name in VOLUMES:
        assert samples.SAMPLES[name].kind == "volume"
    assert samples.SAMPLES["heart"].defects == ("no_self_intersections",)
    for name, (closed, tags, _) in EXPECTED.items():
        assert samples.SAMPLES[name].kind == "surface" and samples.SAMPLES[name].defects == ()
    segmentation = {n for n, smp in samples.SAMPLES.items() if smp.group == "segmentation"}
    assert segmentation == set(SEGMENTATION) and set(samples.SAMPLES) == parametric | segmentation
    for name, (closed, tags, _) in SEGMENTATION.items():
        assert samples.SAMPLES[name].closed == closed and set(samples.SAMPLES[name].tags) == tags
        assert samples.SAMPLES[name].closed == closed
        assert set(samples.SAMPLES[name].tags) == tags


@pytest.mark.parametrize("name", [n for n in EXPECTED if samples.SAMPLES[n].group == "parametric"])
def test_sample_is_valid(name):
    s = default(name)
    closed, tags, nrings = EXPECTED[name]
    reqs = ["nonempty", "finite", "no_degenerate", "no_duplicate_cells", "no_coincident_vertices",
            "manifold", "oriented", "no_self_intersections", "tags"]
    if closed:
        reqs.append("closed")
    if name != "shell":
        reqs.append("outward")
    assert failures(s, reqs) == []
    assert set(map(int, np.unique(s.tags))) == tags
    assert len(extract_rings(s)) == nrings
    assert triangle_quality(s.points, s.triangles).min() >= samples.MIN_QUALITY
    n, _ = topology.triangle_components(s.n_points, s.triangles)
    assert n == (2 if name == "shell" else 1)
    if not closed:  # open chamber surfaces: normals out of the (fan-closed) blood pool
        assert samples.common._fan_closed_volume(s.points, s.triangles) > 0


def test_lv_wall_tag_areas_and_conforming_rings():
    s = default("lv-wall")
    a = areas(s)
    base = -6.0
    r_endo, r_epi = ring_radius(20, 8, base), ring_radius(24, 12, base)
    assert a[5] == pytest.approx(np.pi * (r_epi ** 2 - r_endo ** 2), rel=0.03)
    assert a[6] == pytest.approx(revolution_area(20, 8, base, 20), rel=0.03)
    assert a[7] == pytest.approx(revolution_area(24, 12, base, 24), rel=0.03)
    # volume close to the analytic wall (README: 6 045 mm³)
    assert topology.signed_volume(s.points, s.triangles) == pytest.approx(6045, rel=0.03)
    assert s.points[:, 0].min() == pytest.approx(base, abs=1e-9)
    assert s.points[:, 0].max() == pytest.approx(24, abs=1e-6)
    # ENDO and EPI each end in one ring, at the base plane, sharing its vertices with BASE
    base_vertices = set(np.unique(s.triangles[s.tags == 5]).tolist())
    for tag, radius in ((6, r_endo), (7, r_epi)):
        rings = extract_rings(s, s.tags == tag)
        assert len(rings) == 1
        r = rings[0]
        assert np.allclose(r.points[:, 0], base, atol=1e-9)
        assert np.allclose(np.hypot(r.points[:, 1], r.points[:, 2]), radius, rtol=1e-6)
        assert set(r.vertices.tolist()) <= base_vertices
    assert len(extract_rings(s, s.tags == 5)) == 2


@settings(max_examples=5, deadline=None)
@given(r_endo_short=st.floats(5, 10), r_endo_long=st.floats(15, 28), thickness=st.floats(2.5, 6),
       base_fraction=st.floats(-0.6, 0.3), size=st.floats(1.5, 4))
def test_lv_wall_invariants(r_endo_short, r_endo_long, thickness, base_fraction, size):
    base = base_fraction * r_endo_long
    size = min(size, r_endo_short / 2.5)  # resolve the shape: an inscribed polyhedron loses (h/r)² area
    s = samples.lv_wall(size=size, r_endo_short=r_endo_short, r_endo_long=r_endo_long,
                        r_epi_short=r_endo_short + thickness, r_epi_long=r_endo_long + thickness, base=base)
    assert failures(s, ["closed", "manifold", "oriented", "outward", "no_self_intersections"]) == []
    assert set(np.unique(s.tags).tolist()) == {5, 6, 7}
    a = areas(s)
    assert a[6] == pytest.approx(revolution_area(r_endo_long, r_endo_short, base, r_endo_long), rel=0.05)
    assert a[7] == pytest.approx(revolution_area(r_endo_long + thickness, r_endo_short + thickness, base,
                                                 r_endo_long + thickness), rel=0.05)
    assert np.allclose(s.points[np.unique(s.triangles[s.tags == 5]), 0], base, atol=1e-9)


def test_lv_endo_epi_intersect_in_one_curve_near_the_base():
    endo, epi = default("lv-endo"), default("lv-epi")
    base, ext = -6.0, 3.0
    assert endo.points[:, 0].min() == pytest.approx(base - ext, abs=1e-9)
    assert epi.points[:, 0].min() == pytest.approx(base, abs=1e-9)
    hits = surfaces_intersect(endo.points, endo.triangles, epi.points, epi.triangles)
    assert len(hits) > 10
    # the endocardium crosses only the epicardial cap, and only with its ENDO part
    assert set(epi.tags[hits[:, 1]].tolist()) == {102}
    assert set(endo.tags[hits[:, 0]].tolist()) == {6}
    # the crossing triangles of endo form one band around the base circle
    band = endo.select_cells(np.unique(hits[:, 0]))
    assert topology.triangle_components(band.n_points, band.triangles)[0] == 1
    c = endo.points[endo.triangles[np.unique(hits[:, 0])]].mean(1)
    assert np.all(np.abs(c[:, 0] - base) < 2.5)
    # the two caps are not coplanar
    cap_x = [endo.points[np.unique(endo.triangles[endo.tags == 101])][:, 0],
             epi.points[np.unique(epi.triangles[epi.tags == 102])][:, 0]]
    assert np.ptp(cap_x[0]) < 1e-9 and np.ptp(cap_x[1]) < 1e-9
    assert abs(cap_x[0][0] - cap_x[1][0]) == pytest.approx(ext)
    a_endo, a_epi = areas(endo), areas(epi)
    assert a_endo[6] == pytest.approx(revolution_area(20, 8, base - ext, 20), rel=0.03)
    # the flat caps are exactly the polygons of their rings (inscribed in the analytic circles)
    for surf, tag, radius in ((endo, 101, ring_radius(20, 8, base - ext)), (epi, 102, ring_radius(24, 12, base))):
        (ring,) = extract_rings(surf, surf.tags == tag)
        n = ring.n_points
        assert areas(surf)[tag] == pytest.approx(0.5 * n * radius ** 2 * np.sin(2 * np.pi / n), rel=1e-6)
        assert 0.5 * n * radius ** 2 * np.sin(2 * np.pi / n) == pytest.approx(np.pi * radius ** 2, rel=0.03)


def test_lv_open_and_atrium_face_each_other():
    lv, at = default("lv-open"), default("atrium-open")
    (r1,), (r2,) = extract_rings(lv), extract_rings(at)
    assert r1.n_points != r2.n_points
    assert np.allclose(r1.points[:, 0], -6.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(r1.points - r1.centroid, axis=1), ring_radius(20, 8, -6), rtol=1e-6)
    assert np.allclose(np.linalg.norm(r2.points - r2.centroid, axis=1), ring_radius(14, 7, 2), rtol=1e-6)
    assert r2.centroid == pytest.approx([-9.0, 0.0, 1.0], abs=0.05)
    # the atrium's ring plane is tilted by 8 degrees about y
    angle = np.degrees(np.arccos(abs(r2.normal[0])))
    assert angle == pytest.approx(8.0, abs=0.2)
    assert abs(r2.normal[1]) < 1e-6
    # the atrium lies beyond its ring, the LV beyond its own: no overlap, gap ~3 mm
    assert at.points[:, 0].max() < lv.points[:, 0].min()
    assert r1.centroid[0] - r2.centroid[0] == pytest.approx(3.0, abs=0.05)
    assert len(surfaces_intersect(lv.points, lv.triangles, at.points, at.triangles)) == 0
    assert areas(lv)[1] == pytest.approx(revolution_area(20, 8, -6, 20), rel=0.03)
    assert areas(at)[2] == pytest.approx(revolution_area(14, 7, -14, 2), rel=0.03)


def test_ring_points_option():
    lv = samples.lv_open(ring_points=30)
    at = samples.atrium_open(ring_points=41)
    assert extract_rings(lv)[0].n_points == 30
    assert extract_rings(at)[0].n_points == 41
    assert triangle_quality(at.points, at.triangles).min() >= samples.MIN_QUALITY


def test_biv_wall_matches_sample_data_proportions():
    s = default("biv-wall")
    a = areas(s)
    assert set(a) == {1, 2, 3, 4}
    assert np.allclose(s.bounds(), [[-25, -26, -50], [47, 26, 12]], atol=0.1)
    # the base is the plane z = 12; the two cavities are separate
    base_pts = s.points[np.unique(s.triangles[s.tags == 2])]
    assert np.allclose(base_pts[:, 2], 12.0, atol=1e-9)
    lv_c = s.select_cells(s.tags == 3)
    rv_c = s.select_cells(s.tags == 4)
    assert topology.triangle_components(lv_c.n_points, lv_c.triangles)[0] == 1
    assert topology.triangle_components(rv_c.n_points, rv_c.triangles)[0] == 1
    assert not (set(np.unique(s.triangles[s.tags == 3]).tolist()) & set(np.unique(s.triangles[s.tags == 4]).tolist()))
    # the septum (RV endo on the LV epicardium) separates the cavities by the LV wall thickness
    from scipy.spatial import cKDTree

    d, _ = cKDTree(s.points[np.unique(s.triangles[s.tags == 4])]).query(
        s.points[np.unique(s.triangles[s.tags == 3])])
    assert d.min() == pytest.approx(6.0, abs=0.7)


def test_tube_geometry():
    s = default("tube")
    r1, r2 = extract_rings(s)
    assert {round(r1.centroid[2], 6), round(r2.centroid[2], 6)} == {0.0, 30.0}
    assert np.allclose(np.hypot(s.points[:, 0], s.points[:, 1]), 12.5)
    assert areas(s)[1] == pytest.approx(2 * np.pi * 12.5 * 30, rel=0.01)
    # normals point away from the axis
    n = topology.triangle_normals(s.points, s.triangles)
    c = s.points[s.triangles].mean(1)
    assert np.all(np.einsum("ij,ij->i", n[:, :2], c[:, :2]) > 0)


@settings(max_examples=10, deadline=None)
@given(radius=st.floats(4, 20), length=st.floats(2, 40), size=st.floats(1, 4))
def test_tube_invariants(radius, length, size):
    s = samples.tube(size=size, radius=radius, length=length)
    rings = extract_rings(s)
    assert len(rings) == 2
    n = rings[0].n_points
    assert rings[1].n_points == n
    assert 2 * np.pi * radius / n == pytest.approx(size, rel=0.5)
    assert failures(s, ["manifold", "oriented", "no_degenerate", "no_self_intersections"]) == []
    assert triangle_quality(s.points, s.triangles).min() >= samples.MIN_QUALITY
    assert areas(s)[1] == pytest.approx(2 * np.pi * radius * length, rel=0.05)
    # the staggered rows are antiprism bands inscribed in the cylinder: their volume
    # lies between the inscribed polygonal prism and the cylinder
    prism = 0.5 * n * radius ** 2 * np.sin(2 * np.pi / n) * length
    vol = samples.common._fan_closed_volume(s.points, s.triangles)
    assert prism * (1 - 1e-9) <= vol <= np.pi * radius ** 2 * length


def test_shell_orientation_and_areas():
    s = default("shell")
    a = areas(s)
    assert a[1] == pytest.approx(4 * np.pi * 10 ** 2, rel=0.03)
    assert a[2] == pytest.approx(4 * np.pi * 12 ** 2, rel=0.03)
    n, lab = topology.triangle_components(s.n_points, s.triangles)
    vols = topology.component_signed_volumes(s.points, s.triangles, lab, n)
    inner = int(lab[np.flatnonzero(s.tags == 1)[0]])
    assert vols[inner] < 0 < vols[1 - inner]
    assert np.all(s.tags[lab == inner] == 1)
    # inner normals point to the centre, outer ones away from it
    nrm = topology.triangle_normals(s.points, s.triangles)
    c = s.points[s.triangles].mean(1)
    dots = np.einsum("ij,ij->i", nrm, c)
    assert np.all(dots[s.tags == 1] < 0) and np.all(dots[s.tags == 2] > 0)
    assert sum(vols) == pytest.approx(4 / 3 * np.pi * (12 ** 3 - 10 ** 3), rel=0.03)


@pytest.mark.parametrize("size", [1.05, 2.25])
def test_shell_sizes_where_frontal_meshing_gives_slivers(size):
    # sizes where gmsh's Frontal-Delaunay left slivers at the sphere poles
    s = samples.shell(size=size)
    assert triangle_quality(s.points, s.triangles).min() >= samples.MIN_QUALITY
    assert areas(s)[1] == pytest.approx(4 * np.pi * 10 ** 2, rel=0.03)
    e = np.linalg.norm(s.points[s.triangles[:, 0]] - s.points[s.triangles[:, 1]], axis=1)
    assert 0.7 * size < np.median(e) < 1.1 * size


def test_gmsh_state_is_left_alone():
    import gmsh

    assert not gmsh.isInitialized()
    samples.lv_epi(size=4)
    assert not gmsh.isInitialized()
    gmsh.initialize(argv=["x"], readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("mine")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 7.5)
        samples.lv_epi(size=4)
        assert gmsh.model.getCurrent() == "mine"
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 7.5
    finally:
        gmsh.finalize()


def test_shell_offset_makes_a_thin_side():
    s = samples.shell(offset=1.2)
    inner = s.points[np.unique(s.triangles[s.tags == 1])]
    outer = s.points[np.unique(s.triangles[s.tags == 2])]
    assert np.allclose(np.linalg.norm(outer, axis=1), 12.0)
    assert np.allclose(np.linalg.norm(inner - [1.2, 0, 0], axis=1), 10.0)
    wall = 12.0 - np.linalg.norm(inner, axis=1)       # radial wall thickness at the inner vertices
    assert wall.min() == pytest.approx(0.8, abs=1e-9)   # thin side (+x)
    assert wall.max() == pytest.approx(3.2, abs=1e-9)   # thick side (-x)
    assert inner[np.argmin(wall), 0] > 0
    assert failures(s, ["closed", "manifold", "oriented", "no_self_intersections"]) == []


def test_size_option_controls_resolution_and_is_deterministic():
    coarse = samples.lv_wall(size=3.0)
    fine = samples.lv_wall(size=1.5)
    assert fine.n_cells > 3 * coarse.n_cells
    e = np.linalg.norm(fine.points[fine.triangles[:, 0]] - fine.points[fine.triangles[:, 1]], axis=1)
    assert 0.8 * 1.5 < np.median(e) <= 1.5 * 1.05
    again = samples.lv_wall(size=3.0)
    assert np.array_equal(again.points, coarse.points)
    assert np.array_equal(again.triangles, coarse.triangles)
    assert np.array_equal(again.tags, coarse.tags)


def test_biv_closed_surfaces_bound_the_wall():
    """biv-wall = biv-epi − biv-lv-endo − biv-rv-endo: volumes add up, the caps lie in
    the base plane and the epicardial cap is the base annulus plus the two cavity caps."""
    wall, epi, lv, rv = (default(n) for n in ("biv-wall", "biv-epi", "biv-lv-endo", "biv-rv-endo"))
    vol = {n: topology.signed_volume(m.points, m.triangles) for n, m in
           (("wall", wall), ("epi", epi), ("lv", lv), ("rv", rv))}
    assert vol["wall"] == pytest.approx(vol["epi"] - vol["lv"] - vol["rv"], rel=0.01)
    assert min(vol.values()) > 0
    caps = {102: epi, 103: lv, 104: rv}
    cap_area = {}
    for t, m in caps.items():
        cap_pts = m.points[np.unique(m.triangles[m.tags == t])]
        assert np.allclose(cap_pts[:, 2], 12.0, atol=1e-9)
        cap_area[t] = areas(m)[t]
    assert cap_area[102] == pytest.approx(areas(wall)[2] + cap_area[103] + cap_area[104], rel=0.02)
    # the RV cavity wraps the septum: its cap is a crescent, not convex (its area is well
    # below that of its convex hull)
    from scipy.spatial import ConvexHull

    rv_cap_pts = rv.points[np.unique(rv.triangles[rv.tags == 104])][:, :2]
    assert cap_area[104] < 0.8 * ConvexHull(rv_cap_pts).volume


def test_lv_endo_open_is_the_walls_endocardium():
    w, e = default("lv-wall"), default("lv-endo-open")
    assert areas(e)[6] == pytest.approx(areas(w)[6], rel=1e-12)
    wall_pts = {tuple(p) for p in w.points[np.unique(w.triangles[w.tags == 6])].tolist()}
    assert {tuple(p) for p in e.points.tolist()} == wall_pts
    (ring,) = extract_rings(e)
    assert np.allclose(ring.points[:, 0], -6.0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(VOLUMES))
def test_volume_samples_are_tagged_conforming_tet_meshes(name):
    from cardiomesh_cli.validate import tet_mesh_problems

    m = default(name)
    vtags, ftags = VOLUMES[name]
    wall = default({"lv-tets": "lv-wall", "biv-tets": "biv-wall"}[name])
    assert m.cell_type == "tetra"
    assert set(np.unique(m.volume_tags).tolist()) == vtags and set(np.unique(m.face_tags).tolist()) == ftags
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []
    # the wall's triangles are kept exactly (conforming engine): same corner coordinates, same tags
    key = lambda P, T: sorted(map(tuple, np.sort(P[T].reshape(len(T), -1).round(12), axis=1).tolist()))  # noqa: E731
    assert key(m.points, m.faces) == key(wall.points, wall.triangles)
    assert topology.tet_volumes(m.points, m.cells).sum() == pytest.approx(
        topology.signed_volume(wall.points, wall.triangles), rel=1e-9)


def test_heart_is_seven_overlapping_closed_structures():
    s = default("heart")
    assert set(np.unique(s.tags).tolist()) == set(range(1, 8))
    n, lab = topology.triangle_components(s.n_points, s.triangles)
    assert n == 7
    # each structure alone is a clean closed outward surface ...
    for t in range(1, 8):
        part = s.select_cells(s.tags == t)
        assert failures(part, ["closed", "manifold", "oriented", "outward", "no_self_intersections"]) == [], t
        assert topology.signed_volume(part.points, part.triangles) > 1000  # mm³: every chamber is heart-sized
    # ... but the structures overlap, as in whole-heart templates
    probs = failures(s, ["no_self_intersections"])
    assert probs and "self-intersecting" in probs[0]
    assert failures(s, ["closed", "manifold", "oriented", "outward"]) == []


def test_deterministic_across_processes():
    import hashlib
    import subprocess
    import sys

    code = ("import hashlib; from cardiomesh_cli import samples; s = samples.generate('biv-wall', size=5); "
            "print(hashlib.sha256(s.points.tobytes() + s.triangles.tobytes() + s.tags.tobytes()).hexdigest())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    s = samples.generate("biv-wall", size=5)
    assert out == hashlib.sha256(s.points.tobytes() + s.triangles.tobytes() + s.tags.tobytes()).hexdigest()


@pytest.mark.parametrize("name, params", [
    ("shell", {"inner_radius": 12, "outer_radius": 10}),
    ("shell", {"offset": 5}),
    ("lv-wall", {"r_endo_short": 13}),
    ("lv-wall", {"base": -30}),
    ("lv-wall", {"size": 0}),
    ("tube", {"radius": -1}),
    ("biv-wall", {"lv_wall_thickness": 30}),
    ("lv-wall", {"nonsense": 1}),
    ("lv-wall", {"base": "abc"}),
    ("nosuch", {}),
])
def test_bad_parameters_are_input_errors(name, params):
    with pytest.raises(InputError):
        samples.generate(name, **params)


# ------------------------------------------------------------------------ CLI

def test_cli_writes_valid_tagged_files(tmp_path):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import read_mesh

    out = tmp_path / "epi.vtp"
    assert main(["sample", "lv-epi", "-o", str(out), "--size", "3", "-p", "r_epi_short=13,base=-5"]) == 0
    s = read_mesh(out)
    assert set(np.unique(s.tags).tolist()) == {7, 102}
    assert failures(s, ["closed", "manifold", "outward"]) == []
    assert s.points[:, 0].min() == pytest.approx(-5.0)
    assert np.hypot(s.points[:, 1], s.points[:, 2]).max() == pytest.approx(13.0, rel=0.01)
    assert (tmp_path / "epi.vtp.json").exists()
    # deterministic bytes
    out2 = tmp_path / "epi2.vtp"
    assert main(["sample", "lv-epi", "-o", str(out2), "--size", "3", "-p", "r_epi_short=13,base=-5"]) == 0
    assert np.array_equal(read_mesh(out2).points, s.points)  # (the provenance records the output name)
    for name in ("lv-tets", "heart"):  # the same command twice: the same bytes
        o = tmp_path / f"{name}.vtu"
        assert main(["sample", name, "-o", str(o)]) == 0
        first = o.read_bytes()
        assert main(["sample", name, "-o", str(o)]) == 0
        assert o.read_bytes() == first, name
    stl = tmp_path / "endo.stl"
    assert main(["sample", "lv-endo", "-o", str(stl)]) == 2 and not stl.exists()  # STL has no tags
    assert main(["sample", "lv-endo", "-o", str(stl), "--drop-tags"]) == 0
    assert failures(read_mesh(stl), ["closed", "manifold", "outward"]) == []
    shell = tmp_path / "shell.vtp"
    assert main(["sample", "shell", "-o", str(shell), "-p", "offset=0.5"]) == 0
    assert set(np.unique(read_mesh(shell).tags).tolist()) == {1, 2}


@pytest.mark.parametrize("args", [
    ["sample", "nosuch", "-o", "{out}"],
    ["sample", "lv-wall"],
    ["sample"],
    ["sample", "lv-wall", "-o", "{out}", "-p", "base"],
    ["sample", "lv-wall", "-o", "{out}", "-p", "bogus=1"],
    ["sample", "shell", "-o", "{out}", "-p", "inner_radius=20"],
    ["sample", "tube", "-o", "{out}", "--size", "-1"],
])
def test_cli_errors_exit_2_without_output(tmp_path, args, capsys):
    from cardiomesh_cli.cli import main

    out = tmp_path / "x.vtp"
    rc = main([a.replace("{out}", str(out)) for a in args])
    assert rc == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if "nosuch" in args:
        assert "lv-wall" in err and "biv-wall" in err


def test_cli_list(capsys):
    from cardiomesh_cli.cli import main

    assert main(["sample", "--list"]) == 0
    text = capsys.readouterr().out
    for name in EXPECTED:
        assert name in text


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(samples.SAMPLES))
def test_every_sample_is_deterministic(name, tmp_path):
    """The same name and options give the same bytes: every registered sample, written
    twice by the command to the same name (the provenance records no path)."""
    from cardiomesh_cli.cli import main

    out = tmp_path / "s.vtu"
    assert main(["-q", "sample", name, "-o", str(out)]) == 0
    first = out.read_bytes()
    out.unlink()
    assert main(["-q", "sample", name, "-o", str(out)]) == 0
    assert out.read_bytes() == first
