"""surface-tagger (Section 2.2): simple-, clip-, harmonic-array, connectivity, draw,
constant; the rings and distance commands; the Section 3.2 tagging pipeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.errors import InputError
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.kernels.quality import triangle_quality
from cardiomesh_cli.algorithms.surface_tagger import (clip_array, connectivity, constant, draw_region, harmonic_array, simple_array, tag_border_curves)

from conftest import DATA  # noqa: E402  (the session's generated sample data)


def run(*args):
    from cardiomesh_cli.cli import main

    return main([str(a) for a in args])


def sphere(nsub=4, r=10.0, tags=None):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub)
    tris = s.faces.reshape(-1, 4)[:, 1:]
    return Surface(np.asarray(s.points, float), tris, tags)


def border_vertices(s, tag):
    info = topology.edge_info(s.triangles)
    he_tri = np.repeat(np.arange(s.n_cells), 3)
    a = np.bincount(info.halfedge_edge, weights=(s.tags == tag)[he_tri], minlength=len(info.edges))
    b = np.bincount(info.halfedge_edge, weights=(s.tags != tag)[he_tri], minlength=len(info.edges))
    return np.unique(info.edges[(a > 0) & (b > 0)])


def pl_value(points_on_surface, s0, f0):
    """The input's piecewise-linear f evaluated at points lying on the input surface."""
    import igl

    _, fi, cp = igl.point_mesh_squared_distance(np.ascontiguousarray(points_on_surface), s0.points, s0.triangles)
    tri = s0.triangles[np.asarray(fi)]
    V = s0.points
    bc = igl.barycentric_coordinates(np.asarray(cp), V[tri[:, 0]].copy(), V[tri[:, 1]].copy(), V[tri[:, 2]].copy())
    return np.einsum("ij,ij->i", bc, f0[tri]), np.sqrt(_)


# --------------------------------------------------------------------------- simple-array

def test_simple_array_barycentre_rule_and_options():
    s = sphere(3)
    f = s.points[:, 2].copy()
    out = simple_array(s, f, 2.0, inside_tag=5)
    fc = f[s.triangles].mean(1)
    assert np.array_equal(out.tags == 5, fc <= 2.0) and np.all(out.tags[fc > 2.0] == 1)
    assert np.array_equal(out.points, s.points) and np.array_equal(out.triangles, s.triangles)
    inv = simple_array(s, f, 2.0, inside_tag=5, invert=True)
    assert np.array_equal(inv.tags == 5, fc >= 2.0)
    rng = simple_array(s, f, value_range=(-1.0, 1.0), inside_tag=7, outside_tag=3)
    assert np.array_equal(rng.tags == 7, (fc >= -1) & (fc <= 1)) and set(np.unique(rng.tags)) == {3, 7}
    # exclusion: the excluded tag is untouched
    ex = simple_array(rng, f, 0.5, inside_tag=9, exclude=[7])
    assert np.array_equal(ex.tags == 7, rng.tags == 7) and np.array_equal(ex.tags == 9, (fc <= 0.5) & (rng.tags != 7))


# --------------------------------------------------------------------------- clip-array

def test_clip_array_boundary_exactly_on_level():
    s = sphere(4)
    f = s.points[:, 0] + 0.3 * np.sin(s.points[:, 1])
    sigma = 2.3
    out = clip_array(s, f, sigma, inside_tag=4, store_as="f", snap=0.0)
    assert np.array_equal(out.points[: s.n_points], s.points)           # input vertices bit-exact
    bv = border_vertices(out, 4)
    assert bv.size > 20 and np.all(out.point_data["f"][bv] == sigma)
    # and geometrically: the boundary points lie on the input's piecewise-linear level f = σ
    val, dist = pl_value(out.points[bv], s, f)
    assert np.abs(val - sigma).max() < 1e-9 and dist.max() < 1e-9
    # default snapping: values still exactly σ, positions within 1e-3 of an edge's f-range
    snapped = clip_array(s, f, sigma, inside_tag=4, store_as="f")
    bs = border_vertices(snapped, 4)
    assert np.all(snapped.point_data["f"][bs] == sigma)
    v2, _ = pl_value(snapped.points[bs], s, f)
    span = np.abs(np.diff(f[s.triangles], axis=1)).max()
    assert np.abs(v2 - sigma).max() <= 1e-3 * span
    assert triangle_quality(snapped.points, snapped.triangles).min() > 5e-4
    # conforming and closed, areas kept, the tag is the sub-level set
    info = topology.edge_info(out.triangles)
    assert info.counts.min() == 2 and info.counts.max() == 2 and not info.inconsistent.any()
    a_in = topology.triangle_areas(out.points, out.triangles)
    assert np.isclose(a_in.sum(), topology.triangle_areas(s.points, s.triangles).sum())
    fv = out.point_data["f"][out.triangles]
    assert np.all(fv[out.tags == 4] <= sigma + 1e-12) and np.all(fv[out.tags != 4] >= sigma - 1e-12)


def test_clip_array_range_and_exclude_stay_conforming():
    s = sphere(4)
    s.tags = np.where(s.points[s.triangles].mean(1)[:, 1] > 3, 8, 1).astype(np.int32)
    f = s.points[:, 2]
    out = clip_array(s, f, value_range=(-2.0, 3.0), inside_tag=6, exclude=[8], store_as="f")
    info = topology.edge_info(out.triangles)
    assert info.counts.min() == 2 and info.counts.max() == 2
    area = topology.triangle_areas
    # tag 8 keeps exactly its area (it is only split where it meets a cut edge)
    assert np.isclose(area(out.points, out.triangles[out.tags == 8]).sum(), area(s.points, s.triangles[s.tags == 8]).sum())
    band = out.point_data["f"][out.triangles[out.tags == 6]]
    assert band.min() >= -2.0 - 1e-12 and band.max() <= 3.0 + 1e-12
    bv = border_vertices(out, 6)
    fb = out.point_data["f"][bv]
    on_8 = np.isin(bv, out.triangles[out.tags == 8])
    assert np.all((fb[~on_8] == -2.0) | (fb[~on_8] == 3.0))


# --------------------------------------------------------------------------- harmonic-array

@pytest.mark.parametrize("nsub,sigma", [(3, 2.3), (4, -4.1)])
def test_harmonic_array_conditions(nsub, sigma):
    s = sphere(nsub)
    f = s.points[:, 0] + 0.3 * np.sin(s.points[:, 1])
    out, info = harmonic_array(s, f, sigma, inside_tag=4, store_as="f")
    assert out.n_points == s.n_points and np.array_equal(out.triangles, s.triangles)
    bv = border_vertices(out, 4)
    assert bv.size == info.ring_points > 10
    # every tag-boundary vertex on f = σ: the input's f where the vertex now lies
    val, dist = pl_value(out.points[bv], s, f)
    tol = 1e-6 * s.diagonal()
    assert np.abs(val - sigma).max() <= tol and dist.max() <= tol
    assert np.abs(out.point_data["f"][bv] - sigma).max() == 0
    # no collapsed triangles: quality at least half of the input's
    q_in, q_out = triangle_quality(s.points, s.triangles), triangle_quality(out.points, out.triangles)
    assert q_out.min() >= 0.5 * q_in.min()
    assert info.freed_points > 0            # the fixing-point correction was exercised
    # tags follow the level: inside triangles have f <= σ at their vertices
    fv = out.point_data["f"][out.triangles]
    assert np.all(fv[out.tags == 4].mean(1) <= sigma) and np.all(fv[out.tags != 4].mean(1) >= sigma)


def test_harmonic_array_correction_prevents_collapse():
    from cardiomesh_cli.algorithms.surface_tagger import harmonic as tagging

    s = sphere(3)
    f = s.points[:, 0] + 0.3 * np.sin(s.points[:, 1])
    good, _ = harmonic_array(s, f, 2.3, smooth=0)
    orig = tagging.fixing_point_correction
    try:
        tagging.fixing_point_correction = lambda *a, **k: ([], [])
        bad, _ = harmonic_array(s, f, 2.3, smooth=0)
    finally:
        tagging.fixing_point_correction = orig
    q_good = triangle_quality(good.points, good.triangles).min()
    q_bad = triangle_quality(bad.points, bad.triangles).min()
    assert q_good > q_bad and q_bad < 0.2


def test_harmonic_array_on_sample_with_exclusion():
    s = read_mesh(DATA / "biv_wall.vtp")
    ring = tag_border_curves(s, 2, 3)[0]
    from cardiomesh_cli.kernels.distance import point_ring_distance

    d, _ = point_ring_distance(s.points, ring.points)
    out, info = harmonic_array(s, d, 10.0, inside_tag=9, exclude=[2], store_as="d")
    base_v = np.unique(s.triangles[s.tags == 2])
    interface = np.intersect1d(base_v, s.triangles[s.tags != 2])
    inner = np.setdiff1d(base_v, interface)
    assert np.array_equal(out.points[inner], s.points[inner])             # the excluded base is untouched
    assert np.allclose(out.points[interface, 2], 12.0, atol=1e-9)          # its rim slides in its plane
    area = topology.triangle_areas
    assert np.isclose(area(out.points, out.triangles[s.tags == 2]).sum(), area(s.points, s.triangles[s.tags == 2]).sum(), rtol=1e-3)
    assert np.array_equal(out.tags == 2, s.tags == 2)
    q_in = triangle_quality(s.points, s.triangles)
    assert triangle_quality(out.points, out.triangles).min() >= 0.5 * q_in.min()
    bv = border_vertices(out, 9)
    bv = bv[~np.isin(bv, s.triangles[s.tags == 2])]
    val, _ = pl_value(out.points[bv], s, d)
    assert np.abs(val - 10.0).max() <= 1e-6 * s.diagonal()


# --------------------------------------------------------------------------- connectivity, constant, draw

def test_connectivity_splits_parts():
    a, b = sphere(2), sphere(2)
    b.points = b.points + [30.0, 0, 0]
    s = Surface(np.vstack([a.points, b.points]), np.vstack([a.triangles, b.triangles + a.n_points]),
                np.r_[np.full(a.n_cells, 3), np.full(b.n_cells, 3)])
    cap = np.zeros(s.n_cells, bool)
    cap[: a.n_cells] = a.points[a.triangles].mean(1)[:, 2] > 8      # one connected cap on the first sphere
    s.tags[cap] = 5
    out, mapping = connectivity(s, offset=100)
    assert mapping[3] == [3, 100] and mapping[5] == [5]
    # the largest part (the whole second sphere) keeps tag 3, the first sphere's rest gets 100
    assert set(np.unique(out.tags[a.n_cells:])) == {3} and np.all(out.tags[: a.n_cells][~cap[: a.n_cells]] == 100)
    ex, m2 = connectivity(s, exclude=[5])
    assert 5 not in m2 and np.all(ex.tags[cap] == 5)


def test_constant_with_exclusion():
    s = sphere(2, tags=np.r_[np.full(100, 4), np.full(220, 1)])
    out = constant(s, 7, exclude=[4])
    assert np.all(out.tags[:100] == 4) and np.all(out.tags[100:] == 7)


def test_draw_region_geodesic_loop():
    s = sphere(4)
    th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    cp = np.c_[6 * np.cos(th), 6 * np.sin(th), np.full(8, 8.0)]
    out, info = draw_region(s, cp, inside_tag=3)
    c = s.points[s.triangles].mean(1)
    cap = out.tags == 3
    assert c[cap, 2].min() > 6.5 and np.any(c[cap, 2] > 9.5)           # the small cap around +z
    area = topology.triangle_areas(s.points, s.triangles)
    assert abs(area[cap].sum() - 2 * np.pi * 10 * 2) / (2 * np.pi * 10 * 2) < 0.2
    big, _ = draw_region(s, cp, inside_point=(0, 0, -10), inside_tag=3)
    assert np.array_equal(big.tags == 3, ~cap)


# --------------------------------------------------------------------------- bad input

def test_bad_arrays_rejected():
    s = sphere(2)
    with pytest.raises(InputError, match="values for"):
        simple_array(s, np.zeros(5), 0.0)
    with pytest.raises(InputError, match="not numeric"):
        clip_array(s, np.array(["a"] * s.n_points), 0.0)
    with pytest.raises(InputError, match="would be empty"):
        clip_array(s, s.points[:, 0], -50.0)
    with pytest.raises(InputError, match="would be empty"):
        harmonic_array(s, s.points[:, 0], 50.0, invert=True)
    with pytest.raises(InputError, match="not on the surface"):
        simple_array(Surface(s.points, s.triangles, np.ones(s.n_cells)), s.points[:, 0], 0.0, exclude=[9])


# --------------------------------------------------------------------------- CLI

def test_cli_rings_distance_clip(tmp_path):
    rings = tmp_path / "rings.vtp"
    assert run("rings", DATA / "lv_ellipsoid_endo_open.vtp", "-o", rings) == 0
    from cardiomesh_cli.kernels.polylines import read_polylines

    pts, segs, cd = read_polylines(rings)
    assert len(segs) == 20 and np.allclose(pts[:, 0], -6.0) and cd["label"].tolist() == ["R1"] * 20
    out = tmp_path / "d.vtp"
    assert run("distance", DATA / "lv_ellipsoid_endo_open.vtp", "--to", rings, "--name", "dr", "--vector", "-o", out) == 0
    m = read_mesh(out)
    assert np.isclose(m.point_data["dr"].min(), 0) and m.point_data["dr_vector"].shape == (m.n_points, 3)
    assert np.allclose(np.linalg.norm(m.point_data["dr_vector"], axis=1), m.point_data["dr"])
    clip = tmp_path / "c.vtp"
    assert run("tag", "clip-array", out, "--array", "dr", "--value", "5", "--inside-tag", "2", "--outside-tag", "1", "-o", clip) == 0
    c = read_mesh(clip)
    bv = border_vertices(c, 2)
    assert np.allclose(c.point_data["dr"][bv], 5.0, atol=0)
    # signed distance to a closed surface: the endocardium is inside the epicardium,
    # except where it pokes out through the base cap (x < -6), as segmentations give it
    sd = tmp_path / "sd.vtp"
    assert run("distance", DATA / "lv_ellipsoid_endo_closed.vtp", "--to", DATA / "lv_ellipsoid_epi_closed.vtp",
               "--signed", "--name", "sd", "-o", sd) == 0
    m = read_mesh(sd)
    beyond = m.points[:, 0] < -6.0 - 1e-9
    assert m.point_data["sd"][~beyond].max() <= 1e-9
    assert np.allclose(m.point_data["sd"][beyond], -6.0 - m.points[beyond, 0], atol=1e-6)  # distance to the cap plane


def test_cli_bad_input_exit_2_and_nothing_written(tmp_path, capsys):
    src = tmp_path / "in.vtp"
    s = sphere(2)
    s.point_data["f"] = s.points[:, 0]
    s.point_data["v"] = s.points.copy()
    write_mesh(s, src)
    out = tmp_path / "out.vtp"
    cases = [
        ("tag", "clip-array", src, "--array", "nope", "--value", "0", "-o", out),          # unknown array
        ("tag", "clip-array", src, "--array", "v", "--value", "0", "-o", out),             # 3 components
        ("tag", "simple-array", src, "--array", "f", "--value", "99", "--invert", "-o", out),  # σ above the range
        ("tag", "harmonic-array", src, "--array", "f", "--value", "-99", "-o", out),       # σ below the range
        ("tag", "simple-array", src, "--array", "f", "--value", "0", "--exclude-tags", "4", "-o", out),  # no tags
        ("tag", "simple-array", src, "--value", "0", "-o", out),                           # no array
        ("distance", src, "--to", DATA / "nope.vtp", "-o", out),
        ("rings", DATA / "biv_wall.vtp", "--between", "2,9", "-o", tmp_path / "r.vtp"),    # unknown tag
    ]
    for args in cases:
        capsys.readouterr()
        assert run(*args) == 2, args
        err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("error")]
        assert len(err) == 1 and "Traceback" not in err[0], (args, err)
        assert ".vtp" in err[0], err
    assert not out.exists() and not (tmp_path / "r.vtp").exists()
    # a polyline reference has no inside
    ring = tmp_path / "ring.csv"
    ring.write_text("x,y,z\n0,0,0\n1,0,0\n1,1,0\n")
    assert run("distance", src, "--to", ring, "--signed", "-o", out) == 2 and not out.exists()


def test_cli_draw_and_connectivity(tmp_path):
    s = sphere(3)
    src = tmp_path / "s.vtp"
    write_mesh(s, src)
    loop = tmp_path / "loop.csv"
    th = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    loop.write_text("\n".join(f"{6 * np.cos(t)},{6 * np.sin(t)},8" for t in th))
    out = tmp_path / "d.vtp"
    assert run("tag", "draw", src, "--loop", loop, "--inside-tag", "5", "-o", out) == 0
    d = read_mesh(out)
    assert set(np.unique(d.tags)) == {1, 5} and (d.tags == 5).sum() < d.n_cells / 4
    two = tmp_path / "two.vtp"
    assert run("tag", "draw", src, "--loop", loop, "--inside", "0,0,-10", "--inside-tag", "5", "-o", two) == 0
    assert (read_mesh(two).tags == 5).sum() > 3 * d.n_cells / 4


# --------------------------------------------------------------------------- Section 3.2 end to end

def test_section_3_2_biventricular_tagging(tmp_path):
    """Rings from the original tag borders -> distance -> clip-array at 1 mm ->
    connectivity: LV endocardium, RV endocardium, epicardium and base, matching
    the original tags except within σ of the borders."""
    from cardiomesh_cli.kernels.distance import point_surface_distance
    from cardiomesh_cli.kernels.polylines import read_polylines

    orig = read_mesh(DATA / "biv_wall.vtp")
    bare = orig.copy()
    bare.tags = None
    bare.cell_data = {}
    src = tmp_path / "bare.vtp"
    write_mesh(bare, src)
    rings, dist, clip, conn = (tmp_path / n for n in ("rings.vtp", "d.vtp", "clip.vtp", "conn.vtp"))
    assert run("rings", DATA / "biv_wall.vtp", "--between", "2,1", "--between", "2,3", "--between", "2,4", "-o", rings) == 0
    assert run("distance", src, "--to", rings, "--name", "d_ring", "-o", dist) == 0
    assert run("tag", "clip-array", dist, "--array", "d_ring", "--value", "1", "--inside-tag", "10",
               "--outside-tag", "1", "-o", clip) == 0
    assert run("tag", "connectivity", clip, "--exclude-tags", "10", "--offset", "20", "-o", conn) == 0
    out = read_mesh(conn)
    pts, segs, _ = read_polylines(rings)
    assert len(np.unique(read_polylines(rings)[2]["ring"])) == 3
    # original tag of each output triangle (its centroid lies on an input triangle)
    cen = out.points[out.triangles].mean(1)
    _, _, face = point_surface_distance(cen, orig.points, orig.triangles)
    otag = orig.tags[face]
    from cardiomesh_cli.kernels.distance import point_polyline_distance

    dc, _ = point_polyline_distance(cen, pts, segs)
    area = topology.triangle_areas(out.points, out.triangles)
    # beyond σ plus a margin: the true distance at a centroid differs from its
    # linear interpolant (what the cut follows) by up to ~h²/R on this coarse mesh
    far = dc > 2.0
    fv = out.point_data["d_ring"][out.triangles]
    assert np.all(out.tags[dc < 0.8] == 10)                                  # the bands: within σ
    assert np.all(fv[out.tags == 10] <= 1.0) and np.all(fv[out.tags != 10] >= 1.0)
    for t in (1, 3, 4):   # epicardium, LV and RV endocardium: one tag each, exactly the original region
        new = np.unique(out.tags[far & (otag == t)])
        assert len(new) == 1, (t, new)
        assert np.all(otag[out.tags == new[0]] == t)
    base_tags = np.unique(out.tags[far & (otag == 2)])
    for nt in base_tags:
        assert np.all(otag[out.tags == nt] == 2)
    main_base = max(base_tags, key=lambda nt: area[out.tags == nt].sum())
    assert area[out.tags == main_base].sum() > 0.75 * area[far & (otag == 2)].sum()
    info = topology.edge_info(out.triangles)
    assert info.counts.min() == 2 and info.counts.max() == 2


def test_cli_draw_from_polyline_reproduces_a_tag(tmp_path):
    """The LV annulus (curve between tags 3 and 2) as the loop: the region drawn
    on the untagged wall is exactly the LV endocardium."""
    orig = read_mesh(DATA / "biv_wall.vtp")
    bare = orig.copy()
    bare.tags = None
    src = tmp_path / "bare.vtp"
    write_mesh(bare, src)
    ring, out = tmp_path / "lv.vtp", tmp_path / "drawn.vtp"
    assert run("rings", DATA / "biv_wall.vtp", "--between", "3,2", "-o", ring) == 0
    assert run("tag", "draw", src, "--loop", ring, "--inside-tag", "3", "-o", out) == 0
    d = read_mesh(out)
    assert np.array_equal(d.tags == 3, orig.tags == 3)


def test_cli_clip_array_remesh_keeps_tag_areas(tmp_path):
    s = sphere(3)
    s.point_data["f"] = s.points[:, 2]
    src, cut, rem = tmp_path / "s.vtp", tmp_path / "c.vtp", tmp_path / "r.vtp"
    write_mesh(s, src)
    assert run("tag", "clip-array", src, "--array", "f", "--value", "3.3", "-o", cut) == 0
    assert run("tag", "clip-array", src, "--array", "f", "--value", "3.3", "--remesh", "-o", rem) == 0
    c, r = read_mesh(cut), read_mesh(rem)
    area = topology.triangle_areas
    for t in (1, 2):
        ac, ar = area(c.points, c.triangles[c.tags == t]).sum(), area(r.points, r.triangles[r.tags == t]).sum()
        assert abs(ac - ar) / ac < 0.01
    assert triangle_quality(r.points, r.triangles).min() > 10 * triangle_quality(c.points, c.triangles).min()


def test_cli_harmonic_array_distance_to_ring(tmp_path):
    """harmonic-array from the command line with f = distance to a ring file."""
    s = read_mesh(DATA / "lv_ellipsoid_endo_open.vtp")
    rings, out = tmp_path / "r.vtp", tmp_path / "h.vtp"
    assert run("rings", DATA / "lv_ellipsoid_endo_open.vtp", "-o", rings) == 0
    assert run("tag", "harmonic-array", DATA / "lv_ellipsoid_endo_open.vtp", "--distance-to", rings, "--value", "6",
               "--inside-tag", "9", "--save-array", "d", "-o", out) == 0
    h = read_mesh(out)
    assert h.n_points == s.n_points and np.array_equal(h.triangles, s.triangles)
    bv = border_vertices(h, 9)
    from cardiomesh_cli.kernels.distance import point_ring_distance

    d0, _ = point_ring_distance(s.points, s.points[topology.boundary_loops(s.triangles)[0]])
    val, _ = pl_value(h.points[bv], s, d0)
    assert np.abs(val - 6.0).max() <= 1e-6 * s.diagonal()
    # the open ring is kept exactly (boundary points never move)
    ring = topology.boundary_loops(s.triangles)[0]
    assert np.array_equal(h.points[ring], s.points[ring])
    q0, q1 = triangle_quality(s.points, s.triangles).min(), triangle_quality(h.points, h.triangles).min()
    assert q1 >= 0.5 * q0


def test_harmonic_array_keeps_points_on_their_own_sheet():
    """Two nested sheets 0.2 apart (one surface, two components): no point may be
    pulled onto the other sheet's level curve or surface."""
    a, b = sphere(3, 10.0), sphere(3, 10.2)
    b.points = b.points @ np.array([[0.96, -0.28, 0], [0.28, 0.96, 0], [0, 0, 1.0]])   # different vertices
    s = Surface(np.vstack([a.points, b.points]), np.vstack([a.triangles, b.triangles + a.n_points]))
    f = s.points[:, 0].copy()
    out, info = harmonic_array(s, f, 3.1, inside_tag=4)
    r = np.linalg.norm(out.points, axis=1)
    moved = np.flatnonzero((out.points != s.points).any(1))
    assert moved.size > 0
    # the first sheet's points stay inside radius 10, the second's outside 10.1
    first = moved[moved < a.n_points]
    second = moved[moved >= a.n_points]
    assert r[first].max() <= 10.0 + 1e-9 and r[second].min() >= 10.2 * np.cos(np.deg2rad(8)) - 1e-9


def test_cli_harmonic_array_refuses_collapse(tmp_path):
    """σ finer than the mesh (a 2 mm band on 3 mm triangles): refused, nothing written."""
    s = read_mesh(DATA / "biv_wall.vtp")
    from cardiomesh_cli.kernels.distance import point_polyline_distance, ring_segments

    curves = [c for t in (1, 3, 4) for c in tag_border_curves(s, 2, t)]
    pts = np.vstack([c.points for c in curves])
    offs = np.cumsum([0] + [len(c.points) for c in curves])
    segs = np.vstack([ring_segments(len(c.points)) + o for c, o in zip(curves, offs)])
    s.point_data["d"], _ = point_polyline_distance(s.points, pts, segs)
    s.tags = None
    src, out = tmp_path / "s.vtp", tmp_path / "h.vtp"
    write_mesh(s, src)
    assert run("tag", "harmonic-array", src, "--array", "d", "--value", "1", "-o", out) == 2
    assert not out.exists()
    assert run("tag", "harmonic-array", src, "--array", "d", "--value", "1", "--min-quality-ratio", "0", "-o", out) == 0


def test_cli_constant_tags_everything_but_the_excluded(cli, tmp_path):
    from conftest import DATA as _DATA

    out = tmp_path / "c.vtp"
    r = cli("tag", "constant", _DATA / "lv_ellipsoid_wall.vtp", "--inside-tag", "42", "--exclude-tags", "5", "-o", out)
    assert r.code == 0, r.err
    s = read_mesh(out)
    ref = read_mesh(_DATA / "lv_ellipsoid_wall.vtp")
    assert np.array_equal(s.tags == 5, ref.tags == 5)
    assert set(np.unique(s.tags)) == {5, 42}
    assert np.array_equal(s.triangles, ref.triangles) and np.array_equal(s.points, ref.points)
    r = cli("tag", "constant", _DATA / "lv_ellipsoid_wall.vtp", "--exclude-tags", "99", "-o", tmp_path / "x.vtp")
    assert r.code == 2 and not (tmp_path / "x.vtp").exists()


def _connectivity_reference(s, offset=None, exclude=()):
    """connectivity as it was (one sort of the edge keys, scipy's components, the
    (m, 3, 3) centroids): what the fast one must give, bit for bit."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from cardiomesh_cli.algorithms.surface_tagger.arrays import active_cells
    from cardiomesh_cli.kernels.levelset import unique_sorted

    act = active_cells(s, exclude)
    tags = s.with_tags_or(1).astype(np.int64)
    m = s.n_cells
    a, b, _key = topology.triangle_pairs(s.triangles, s.n_points)
    keep = (tags[a] == tags[b]) & act[a] & act[b]
    g = coo_matrix((np.ones(int(keep.sum()), np.int8), (a[keep], b[keep])), shape=(m, m))
    ncomp, lab = connected_components(g, directed=False)
    area = topology.triangle_areas(s.points, s.triangles)
    comp_area = np.bincount(lab, weights=area, minlength=ncomp)
    comp_tag = np.zeros(ncomp, np.int64)
    comp_tag[lab] = tags
    comp_act = np.zeros(ncomp, bool)
    comp_act[lab] = act
    cc = s.points[s.triangles].mean(1) * area[:, None]
    cen = np.stack([np.bincount(lab, weights=cc[:, k], minlength=ncomp) for k in range(3)], 1)
    cen /= np.maximum(comp_area, 1e-300)[:, None]
    nxt = int(tags.max()) + 1 if offset is None else int(offset)
    new_of_comp = comp_tag.copy()
    mapping = {}
    taken = set(unique_sorted(tags).tolist())
    for t in np.unique(comp_tag[comp_act]):
        comps = np.flatnonzero((comp_tag == t) & comp_act)
        comps = sorted(comps.tolist(), key=lambda c: (-round(comp_area[c], 9), *np.round(cen[c], 6).tolist()))
        parts = [int(t)]
        for c in comps[1:]:
            while nxt in taken:
                nxt += 1
            new_of_comp[c] = nxt
            parts.append(nxt)
            taken.add(nxt)
            nxt += 1
        mapping[int(t)] = parts
    return new_of_comp[lab].astype(np.int32), mapping


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), nsub=st.integers(0, 2), keep=st.floats(0.3, 1.0), ntags=st.integers(1, 4),
       soup=st.booleans(), checked=st.booleans(), exclude=st.booleans())
def test_connectivity_is_the_reference(seed, nsub, keep, ntags, soup, checked, exclude):
    """Random tags on a random part of a sphere (or a triangle soup with edges of three
    and more triangles), with the edge table of the input check known or not: the same
    tags and mapping as the plain implementation."""
    from cardiomesh_cli.validate import SurfaceFacts

    rng = np.random.default_rng(seed)
    base = sphere(nsub)
    F = base.triangles[rng.random(base.n_cells) < keep]
    if soup:
        F = np.vstack([F, rng.integers(0, base.n_points, (5, 3))])
        F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    if len(F) == 0:
        return
    F = F[rng.permutation(len(F))]
    s = Surface(base.points, F, rng.integers(1, ntags + 1, len(F)).astype(np.int32))
    ex = [int(s.tags[0])] if exclude and ntags > 1 else []
    if checked:
        SurfaceFacts.of(s).edges
    tags, mapping = _connectivity_reference(s, 50, ex)
    out, got = connectivity(s, 50, ex)
    assert np.array_equal(out.tags, tags) and got == mapping


def test_retagging_commands_take_a_non_manifold_segmentation(tmp_path, cli):
    """simple-array and constant keep every point and triangle (only the tags change): they
    need no topology and check none, so a label map's non-manifold surface can be tagged
    before repair; its triangles come back bit for bit.  connectivity needs the edges of a
    manifold surface and still says so."""
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.validate import failures

    s = generate("seg-heart", voxel=2.0)
    assert failures(s, ["manifold"])
    src = tmp_path / "heart.vtp"
    s.point_data["z"] = s.points[:, 2].copy()
    write_mesh(s, src)
    r = cli("tag", "constant", src, "--tag", "9", "--exclude-tags", "1", "-o", tmp_path / "c.vtp")
    assert r.code == 0, r.err
    c = read_mesh(tmp_path / "c.vtp")
    assert np.array_equal(c.points, s.points) and np.array_equal(c.triangles, s.triangles)
    assert set(np.unique(c.tags)) == {1, 9}
    r = cli("tag", "simple-array", src, "--array", "z", "--value", "0", "-o", tmp_path / "a.vtp")
    assert r.code == 0, r.err
    a = read_mesh(tmp_path / "a.vtp")
    assert np.array_equal(a.triangles, s.triangles) and (a.tags == 2).any()
    r = cli("tag", "connectivity", src, "-o", tmp_path / "k.vtp")
    assert r.code == 2 and "non-manifold" in r.err


def test_shortest_paths_say_which_targets_they_miss():
    """``geodesic.shortest_paths``: None for a target on another piece or beyond ``limit``, and
    the draw tagger's loop refuses control points on two pieces."""
    from cardiomesh_cli.kernels.geodesic import edge_graph, shortest_paths, trace_loop

    # two triangles apart: 0-1-2 and 3-4-5
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [5, 1, 0]], float)
    T = np.array([[0, 1, 2], [3, 4, 5]])
    g = edge_graph(P, T)
    paths = shortest_paths(g, np.array([0, 0, 0]), np.array([2, 4, 1]))
    assert paths[0].tolist() == [0, 2] and paths[1] is None and paths[2].tolist() == [0, 1]
    assert shortest_paths(g, np.array([0]), np.array([1]), limit=0.5) == [None]
    with pytest.raises(InputError, match="disconnected"):
        trace_loop(Surface(P, T), [[0, 0, 0], [1, 0, 0], [5, 0, 0]])
