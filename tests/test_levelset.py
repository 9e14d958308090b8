"""Exact level-set cuts: conforming, on the level, original vertices untouched, area kept."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.kernels.levelset import clip_surface, cut_surface, cut_surface_full
from cardiomesh_cli.mesh import Surface


def sphere(nsub=3, r=10.0):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub)
    return Surface(np.asarray(s.points, float), s.faces.reshape(-1, 4)[:, 1:], np.full(s.n_cells, 7, np.int32),
                   point_data={"x": np.asarray(s.points[:, 0], float), "k": np.arange(s.n_points)},
                   cell_data={"cid": np.arange(s.n_cells)})


def check_cut(s, f, level):
    c = cut_surface_full(s, f, level)
    out = c.surface
    # original vertices bit-exact, new vertices appended
    assert np.array_equal(out.points[: s.n_points], s.points)
    info = topology.edge_info(out.triangles)
    assert info.counts.max() <= 2 and not info.inconsistent.any()
    assert np.isclose(topology.triangle_areas(out.points, out.triangles).sum(),
                      topology.triangle_areas(s.points, s.triangles).sum(), rtol=1e-12)
    # every output triangle lies on one side: its vertex values do not straddle the level
    v = c.values[out.triangles] - level
    assert not np.any((v.max(1) > 0) & (v.min(1) < 0))
    assert np.all(np.where(c.side[:, None] > 0, v >= 0, v <= 0))
    # the interface between sides has all its vertices exactly on the level
    tri_side = np.repeat(c.side, 3)
    he_edge = info.halfedge_edge
    e_side_min = np.full(len(info.edges), 2)
    e_side_max = np.full(len(info.edges), -2)
    np.minimum.at(e_side_min, he_edge, tri_side)
    np.maximum.at(e_side_max, he_edge, tri_side)
    iface = info.edges[(e_side_min < 0) & (e_side_max > 0)]
    assert np.all(c.values[iface] == level)
    return c, iface


def test_plane_cut_on_sphere_is_exact():
    s = sphere(3)
    c, iface = check_cut(s, s.points[:, 0], 2.5)
    out = c.surface
    assert s.n_points < out.n_points
    assert np.allclose(out.points[iface.ravel(), 0], 2.5, atol=1e-12)
    assert topology.edge_info(out.triangles).counts.min() == 2   # still closed
    # arrays: interpolated point data, copied cell data and tags
    assert np.allclose(out.point_data["x"], out.points[:, 0])
    assert np.array_equal(out.cell_data["cid"], c.parent)
    assert np.all(out.tags == 7)
    # area below the plane = analytic spherical cap (inscribed polyhedron: within 2 %)
    below = topology.triangle_areas(out.points, out.triangles[c.side < 0]).sum()
    assert abs(below - 2 * np.pi * 10 * (10 + 2.5)) / below < 0.02


def test_vertices_on_level_not_duplicated():
    s = sphere(2)
    level = float(s.points[5, 0])  # a vertex exactly on the level
    c, iface = check_cut(s, s.points[:, 0], level)
    assert 5 in set(iface.ravel())
    assert not np.any(np.all(np.isclose(c.surface.points[s.n_points:], s.points[5]), axis=1))


def test_snapping_avoids_slivers():
    s = sphere(2)
    f = s.points[:, 0].copy()
    level = float(f[3]) + 1e-9
    c, _ = check_cut(s, f, level)
    from cardiomesh_cli.kernels.quality import triangle_quality

    q = triangle_quality(c.surface.points, c.surface.triangles)
    assert q.min() > 1e-4


def test_clip_keeps_one_side():
    s = sphere(3)
    below, vb = clip_surface(s, s.points[:, 2], 0.0, keep="below")
    above, va = clip_surface(s, s.points[:, 2], 0.0, keep="above")
    assert np.all(below.points[:, 2] <= 1e-12) and np.all(above.points[:, 2] >= -1e-12)
    a = topology.triangle_areas
    assert np.isclose(a(below.points, below.triangles).sum() + a(above.points, above.triangles).sum(),
                      a(s.points, s.triangles).sum())
    ring = topology.boundary_loops(below.triangles)
    assert len(ring) == 1 and np.allclose(below.points[ring[0], 2], 0.0, atol=1e-12)
    assert np.all(vb[ring[0]] == 0.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.floats(-0.8, 0.8))
def test_random_function_cut_invariants(seed, level):
    s = sphere(2)
    rng = np.random.default_rng(seed)
    f = np.sin(s.points @ rng.normal(size=3) / 5.0)
    if rng.uniform() < 0.3:  # many vertices exactly on the level
        f = np.round(f * 4) / 4
        level = 0.25
    check_cut(s, f, level)


def test_cut_surface_api():
    s = sphere(2)
    out, vals, side = cut_surface(s, s.points[:, 1], 0.3)
    assert len(vals) == out.n_points and len(side) == out.n_cells
    assert set(np.unique(side)) == {-1, 1}


def test_region_limited_cut_stays_conforming():
    s = sphere(3)
    region = s.points[s.triangles].mean(1)[:, 1] > 0          # only the y > 0 half
    c = cut_surface_full(s, s.points[:, 0], 1.0, region=region)
    out = c.surface
    info = topology.edge_info(out.triangles)
    assert info.counts.min() == 2 and info.counts.max() == 2   # closed, conforming
    assert np.array_equal(out.points[: s.n_points], s.points)
    # no cut inside the excluded part: new points only where the region touches
    new = out.points[s.n_points:]
    assert np.all(new[:, 1] > -1.0)
    # region triangles never straddle the level
    rin = region[c.parent]
    v = c.values[out.triangles[rin]] - 1.0
    assert not np.any((v.max(1) > 0) & (v.min(1) < 0))
    assert np.isclose(topology.triangle_areas(out.points, out.triangles).sum(),
                      topology.triangle_areas(s.points, s.triangles).sum(), rtol=1e-12)


def test_near_level_vertex_never_gives_degenerate_triangles():
    from cardiomesh_cli.validate import failures

    s = sphere(4)
    f = s.points[:, 2].copy()
    level = f.max() - 1e-7                 # just below the pole: corner triangles of area ~1e-11 × parent
    assert failures(cut_surface_full(s, f, level, snap=0.0, min_area=0.0).surface, ["no_degenerate"])
    c = cut_surface_full(s, f, level, snap=0.0)
    assert not failures(c.surface, ["no_degenerate", "manifold"])
    assert np.array_equal(c.surface.points[: s.n_points], s.points)
