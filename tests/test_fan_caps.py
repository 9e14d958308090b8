"""Caps made as fans from the centroid of their ring (issue 13): what hand capping and
``cardiomesh cap`` give, and what the published capped LV cavity has.

Over a jagged ring such a fan is all needles (13 mm spokes over 0.05-1 mm ring edges),
a few turned over where the ring is not star-shaped about its centroid.  Three things
went wrong on them: the needles' dihedrals became ridges MMG kept (worst triangle
0.07-0.12), MMG rebuilt the long triangles as curved patches (cap area +2.4 % to
+3.7 %), and a fan off its ring's plane (a cone) was taken for a planar tag and
flattened, its border pulled up the wall (cap area -7 % to -13 %).  And ``cap`` wrote
folded fans over jagged rings.  The sample ``seg-lv-cavity --param cone_caps=H``
reproduces the fans."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from cardiomesh_cli.algorithms import remeshing
from cardiomesh_cli.algorithms.remeshing import remesh_surface
from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.samples import generate
from cardiomesh_cli.samples.segmentation import AORTIC_CAP, CAVITY_WALL, MITRAL_CAP
from cardiomesh_cli.validate import failures

CAPS = (MITRAL_CAP, AORTIC_CAP)
CLEAN = ["closed", "manifold", "oriented", "outward", "no_self_intersections", "no_degenerate"]


def tag_areas(s: Surface) -> dict[int, float]:
    return topology.tag_areas(s.points, s.triangles, s.with_tags_or(0))


def asked(area: float, h: float) -> float:
    return area / (np.sqrt(3.0) / 4.0 * h * h)


@pytest.fixture(scope="module")
def cone3():
    """The full-size cavity with both caps as fans from a point 3 mm outside their ring."""
    return generate("seg-lv-cavity", cone_caps=3.0)


# ------------------------------------------------------------------ the sample


def test_cone_caps_sample_is_clean_and_made_of_needles(cone3):
    assert failures(cone3, CLEAN) == []
    q = quality.triangle_quality(cone3.points, cone3.triangles)
    for cap in CAPS:
        fan = cone3.triangles[cone3.tags == cap]
        apex = np.bincount(fan.ravel()).argmax()
        assert (fan == apex).any(1).all()                          # one fan per cap
        assert np.percentile(q[cone3.tags == cap], 95) < 0.15      # needles
    # the planar caps are still the default (ear-clipped: no point of a cap's own), and the
    # height is bounded
    flat = generate("seg-lv-cavity")
    walls = set(np.unique(flat.triangles[flat.tags == CAVITY_WALL]).tolist())
    for cap in CAPS:
        assert set(np.unique(flat.triangles[flat.tags == cap]).tolist()) <= walls
        own = set(np.unique(cone3.triangles[cone3.tags == cap]).tolist()) - set(
            np.unique(cone3.triangles[cone3.tags == CAVITY_WALL]).tolist())
        assert len(own) == 1                                       # the apex
    from cardiomesh_cli.errors import InputError

    with pytest.raises(InputError, match="cone_caps"):
        generate("seg-lv-cavity", cone_caps=9.0)


# ------------------------------------------------------------------ remeshing them


@pytest.mark.parametrize("h", [1.0, 1.5, 2.5])
def test_remesh_cone_caps_meets_the_figures(cone3, h):
    out = remesh_surface(cone3, h)
    assert failures(out, CLEAN) == []
    L = quality.edge_lengths(out.points, out.triangles)
    assert np.mean((L >= 0.5 * h) & (L <= 2.0 * h)) >= 0.99
    # measured: worst 0.79-0.83 (0.074 before: the needles' ridges)
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.7
    before, after = tag_areas(cone3), tag_areas(out)
    # measured: wall -0.7 to -1.2 %, mitral +0.05 to -0.24 %, aortic -1.75 to -2.40 % (-1.97 to
    # -2.73 % before the ring's chords were given their area back, ``STAIRCASE_RING_AREA``; what is
    # left is the jagged ring's: at 1.5 the fan from the same apex over the remeshed ring, which
    # encloses the same plane area, has 1.6 % less area than over the input's wiggles, and MMG's
    # rounding of the apex region 0.2 %); before: +3.7 % / +2.3 % at 1.5 (the long triangles'
    # curved patches)
    assert abs(after[CAVITY_WALL] / before[CAVITY_WALL] - 1) < 0.02
    assert abs(after[MITRAL_CAP] / before[MITRAL_CAP] - 1) < 0.005
    assert abs(after[AORTIC_CAP] / before[AORTIC_CAP] - 1) < (0.02 if h < 2 else 0.025)
    for t, a in after.items():
        assert (out.tags == t).sum() <= 1.5 * asked(a, h), t


def test_without_the_needle_rule_the_spokes_become_ridges(cone3, monkeypatch):
    """What CREASE_MIN_QUALITY does: the needles' spokes are no creases, and nothing else
    on the cone-capped cavity is.  (With the branching rule off: a fan's spokes are a star,
    which CREASE_MAX_BRANCHING leaves out as well.)"""
    monkeypatch.setattr(remeshing, "CREASE_MAX_BRANCHING", 0.0)
    ridges = remeshing.crease_edges(cone3.points, cone3.triangles, cone3.tags, remeshing.CREASE_ANGLE, 4.5)
    monkeypatch.setattr(remeshing, "CREASE_MIN_QUALITY", 0.0)
    spurious = remeshing.crease_edges(cone3.points, cone3.triangles, cone3.tags, remeshing.CREASE_ANGLE, 4.5)
    apexes = [np.bincount(cone3.triangles[cone3.tags == c].ravel()).argmax() for c in CAPS]
    assert not np.isin(ridges, apexes).any()
    assert np.isin(spurious, apexes).any(1).sum() >= 2           # spokes from an apex
    out = remesh_surface(cone3, 1.5)
    assert quality.triangle_quality(out.points, out.triangles).min() < 0.3   # measured 0.07


def test_without_the_split_the_long_triangles_bulge(cone3, monkeypatch):
    monkeypatch.setattr(remeshing, "STAIRCASE_SPLIT_LONG", 0.0)
    out = remesh_surface(cone3, 1.5)
    before, after = tag_areas(cone3), tag_areas(out)
    assert max(after[c] / before[c] - 1 for c in CAPS) > 0.02        # measured +3.7 %


def test_a_cone_is_not_planar_and_its_apex_stays_in_the_smoothing(cone3):
    from cardiomesh_cli.kernels import feature_smoothing as fs

    spacing = float(np.median(quality.edge_lengths(cone3.points, cone3.triangles)))
    flat = generate("seg-lv-cavity")
    assert set(fs.planar_tags(flat.points, flat.triangles, flat.tags, spacing)) == set(CAPS)
    # the fans' centroids all lie at a third of the apex's height: a plane by them alone
    assert fs.planar_tags(cone3.points, cone3.triangles, cone3.tags, spacing) == {}
    p = fs.smooth_keeping_features(cone3.points, cone3.triangles, cone3.tags, 5)
    apexes = [np.bincount(cone3.triangles[cone3.tags == c].ravel()).argmax() for c in CAPS]
    assert np.array_equal(p[apexes], cone3.points[apexes])
    moved = np.linalg.norm(p - cone3.points, axis=1)
    assert (moved[cone3.triangles[cone3.tags == CAVITY_WALL].ravel()] > 0).mean() > 0.5


def test_a_low_cone_is_flattened_onto_its_ring_not_its_mean_plane():
    """A fan 1 mm off its ring is planar within the voxel noise: it goes onto the ring's plane
    (the cut's), its border stays.  Taken onto the mean plane of its triangles (a third of
    the way up), the border was pulled up the wall: wall +2.5 %, caps -1.4 / -7 %."""
    from cardiomesh_cli.kernels import feature_smoothing as fs

    s = generate("seg-lv-cavity", cone_caps=1.0)
    p, tags = fs.sharpen_planar_creases(s.points, s.triangles, s.tags)
    assert np.array_equal(tags, s.tags)
    before, after = tag_areas(s), topology.tag_areas(p, s.triangles, tags)
    assert abs(after[CAVITY_WALL] / before[CAVITY_WALL] - 1) < 1e-9          # the wall untouched
    flattened = []
    for cap in CAPS:
        fan = s.triangles[s.tags == cap]
        apex = np.bincount(fan.ravel()).argmax()
        ring = np.setdiff1d(np.unique(fan), [apex])
        assert np.array_equal(p[ring], s.points[ring])
        c, nrm = s.points[ring].mean(0), np.linalg.svd(s.points[ring] - s.points[ring].mean(0))[2][2]
        assert abs((s.points[apex] - c) @ nrm) == pytest.approx(1.0)
        if np.array_equal(p[apex], s.points[apex]):
            # the aortic ring is not star-shaped about its centroid: flat, its fan would turn
            # triangles over, so the apex stays (the guard)
            continue
        flattened.append(cap)
        assert abs((p[apex] - c) @ nrm) < 1e-6
        assert 0 < 1 - after[cap] / before[cap] < 0.01                   # the cone's slope, 1 mm over 8-12 mm
    assert flattened == [MITRAL_CAP]


# ------------------------------------------------------------------ split_long_edges


def _fan_disk(n: int = 24, r: float = 10.0):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = np.vstack([np.c_[r * np.cos(th), r * np.sin(th), np.zeros(n)], [[0.0, 0.0, 0.0]]])
    T = np.stack([np.arange(n), (np.arange(n) + 1) % n, np.full(n, n)], 1)
    return P, T


def test_split_long_edges_on_a_fan_keeps_the_ring_and_the_area():
    P, T = _fan_disk()
    G = np.where(np.arange(len(T)) % 2 == 0, 1, 2).astype(np.int32)
    sizes = np.linspace(1.0, 2.0, len(P))
    P2, T2, G2, (s2,) = topology.split_long_edges(P, T, G, 3.0, point_values=(sizes,))
    assert np.array_equal(P2[:len(P)], P) and np.allclose(P2[:, 2], 0.0)
    a0, a1 = topology.tag_areas(P, T, G), topology.tag_areas(P2, T2, G2)
    assert all(np.isclose(a0[t], a1[t], rtol=1e-12) for t in a0)
    info = topology.edge_info(T2)
    inner = info.edges[info.counts == 2]
    assert np.linalg.norm(P2[inner[:, 0]] - P2[inner[:, 1]], axis=1).max() <= 3.0
    ring = info.edges[info.counts == 1]                   # the boundary is never split
    assert len(ring) == 24 and set(ring.ravel()) <= set(range(24))
    assert not info.inconsistent.any()
    # new points: the mean of their edge's values; every normal still up
    nrm = topology.triangle_normals(P2, T2)
    assert (nrm[:, 2] > 0).all()
    assert s2.shape == (len(P2),) and np.all((s2 >= 1.0) & (s2 <= 2.0))
    # a per-point limit, and frozen edges kept whole
    spoke = np.array([[0, 24]])
    P3, T3, _, _ = topology.split_long_edges(P, T, G, np.full(len(P), 3.0), frozen_edges=spoke)
    e3 = topology.edge_info(T3).edges
    assert ((e3[:, 0] == 0) & (e3[:, 1] == 24)).any()
    # nothing long: the same arrays back
    P4, T4, G4, _ = topology.split_long_edges(P, T, G, 100.0)
    assert P4 is P or np.array_equal(P4, P)
    assert np.array_equal(T4, T) and np.array_equal(G4, G)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(level=st.integers(0, 2), scale=st.floats(0.3, 3.0), seed=st.integers(0, 10_000))
def test_split_long_edges_invariants_on_closed_surfaces(level, scale, seed):
    """On a jittered closed sphere and any limit: closed, manifold, oriented as before,
    the same area and volume, the original points unmoved, every edge within the limit."""
    from conftest import icosphere

    P, T = icosphere(10.0, level)
    rng = np.random.Generator(np.random.PCG64(seed))
    P = P * (1.0 + 0.1 * rng.random((len(P), 1)))
    G = rng.integers(1, 4, len(T)).astype(np.int32)
    limit = scale * float(np.median(quality.edge_lengths(P, T)))
    P2, T2, G2, _ = topology.split_long_edges(P, T, G, limit)
    s = Surface(P2, T2, G2)
    assert failures(s, ["closed", "manifold", "oriented", "outward"]) == []
    assert np.array_equal(P2[:len(P)], P)
    assert np.isclose(topology.signed_volume(P2, T2), topology.signed_volume(P, T), rtol=1e-12)
    a0, a1 = topology.tag_areas(P, T, G), topology.tag_areas(P2, T2, G2)
    assert all(np.isclose(a0[t], a1[t], rtol=1e-12) for t in a0)
    assert quality.edge_lengths(P2, T2).max() <= limit * (1 + 1e-12)


# ------------------------------------------------------------------ cap --fill


def _open_cavity():
    s = generate("seg-lv-cavity", semi_axis_x=12.0, semi_axis_y=10.0, semi_axis_z=18.0)
    keep = s.tags == CAVITY_WALL
    used, inv = np.unique(s.triangles[keep], return_inverse=True)
    return s, Surface(s.points[used], inv.reshape(-1, 3), s.tags[keep])


def test_cap_meshes_a_jagged_ring_whose_fan_would_fold():
    from cardiomesh_cli.algorithms.capping import cap_rings, fan_folds
    from cardiomesh_cli.kernels.rings import extract_rings

    full, wall = _open_cavity()
    rings = extract_rings(wall)
    folds = [fan_folds(r) for r in rings]
    assert any(folds)                                          # a segmentation's cut is jagged
    fan, rep_fan = cap_rings(wall, fill="fan")
    assert failures(fan, ["no_self_intersections"]) != []      # the fan over it crosses itself
    out, report = cap_rings(wall)
    assert failures(out, CLEAN) == []
    assert [how for *_, how in report] == ["mesh" if f else "fan" for f in folds]
    # the ring's points and the wall's triangles as they were; the meshed cap in the ring's
    # plane, with the area of the cavity's own (ear-clipped) cap over the same ring
    assert np.array_equal(out.points[:wall.n_points], wall.points)
    assert np.array_equal(out.triangles[:wall.n_cells], wall.triangles)
    a = tag_areas(out)
    full_caps = sorted(tag_areas(full)[c] for c in CAPS)
    assert np.allclose(sorted(a[t] for _l, t, *_ in report), full_caps, rtol=1e-9)
    for (_l, t, _k, how), r in zip(report, rings):
        if how != "mesh":
            continue
        pts = out.points[np.unique(out.triangles[out.tags == t])]
        assert np.abs((pts - r.centroid) @ r.normal).max() < 1e-9 * 50
        q = quality.triangle_quality(out.points, out.triangles[out.tags == t])
        assert np.median(q) > 0.8                              # regular, not needles


def test_cap_mesh_of_a_saddle_ring_is_harmonic_and_clean():
    """A tube whose end is saddle-shaped (as a mitral annulus): the meshed cap passes through
    the ring, its heights between the ring's (the maximum principle)."""
    from cardiomesh_cli.algorithms.capping import cap_rings

    n, m, R, Lz = 48, 20, 8.0, 16.0
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    z = np.linspace(0, 1, m)[:, None] * (Lz + 2.0 * np.cos(2 * th)[None, :])
    P = np.c_[np.tile(R * np.cos(th), m), np.tile(R * np.sin(th), m), z.ravel()]
    i, j = np.meshgrid(np.arange(m - 1), np.arange(n), indexing="ij")
    a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
    T = np.vstack([np.c_[a.ravel(), b.ravel(), d.ravel()], np.c_[a.ravel(), d.ravel(), c.ravel()]])
    tube = Surface(P, T, np.ones(len(T), np.int32))
    out, report = cap_rings(tube, fill="mesh")
    assert [how for *_, how in report] == ["mesh", "mesh"]
    assert failures(out, CLEAN) == []
    for _l, t, _k, _how in report:
        pts = out.points[np.unique(out.triangles[out.tags == t])]
        if pts[:, 2].mean() > Lz / 2:
            inner = pts[np.linalg.norm(pts[:, :2], axis=1) < R - 1e-6]
            assert len(inner) and inner[:, 2].min() >= Lz - 2.0 - 1e-9 and inner[:, 2].max() <= Lz + 2.0 + 1e-9
            assert np.ptp(inner[:, 2]) > 0.5                   # not flat: it follows the saddle


def test_cli_cap_fill(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh, write_mesh

    _full, wall = _open_cavity()
    src = tmp_path / "wall.vtp"
    write_mesh(wall, src)
    r = cli("cap", src, "-o", tmp_path / "auto.vtp")
    assert r.code == 0, r.err
    assert "mesh (its fan from the centroid would fold)" in r.err
    r = cli("cap", src, "-o", tmp_path / "mesh.vtp", "--fill", "mesh")
    assert r.code == 0 and r.err.count(", mesh") == 2, r.err
    assert failures(read_mesh(tmp_path / "mesh.vtp"), CLEAN) == []
    r = cli("cap", src, "-o", tmp_path / "bad.vtp", "--fill", "spiral")
    assert r.code == 2 and r.err.count("error:") == 1 and "spiral" in r.err
    assert not (tmp_path / "bad.vtp").exists()


def _stair_tube(n: int, R: float, step: float, seed: int) -> Surface:
    """An open tube whose top ring is a polar staircase (radial and tangential steps in turn,
    as a voxel cut gives): not star-shaped where a radial step points at the centre."""
    rng = np.random.Generator(np.random.PCG64(seed))
    gaps = 0.2 + rng.random(n)
    th = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = R + step * rng.integers(0, 3, n)
    top = []
    for k in range(n):                     # (r_k, θ_k) then (r_{k+1}, θ_k + a little): a radial step
        top.append((r[k], th[k]))
        top.append((r[(k + 1) % n], th[k] + 0.05 * gaps[(k + 1) % n] / gaps.sum() * 2 * np.pi))
    top = np.array(top)
    m = len(top)
    ring_top = np.c_[top[:, 0] * np.cos(top[:, 1]), top[:, 0] * np.sin(top[:, 1]), np.full(m, 10.0)]
    ring_bot = np.c_[top[:, 0] * np.cos(top[:, 1]), top[:, 0] * np.sin(top[:, 1]), np.zeros(m)]
    P = np.vstack([ring_bot, ring_top])
    j = np.arange(m)
    a, b, c, d = j, (j + 1) % m, m + j, m + (j + 1) % m
    T = np.vstack([np.c_[a, b, d], np.c_[a, d, c]])
    return Surface(P, T, np.ones(len(T), np.int32))


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(8, 60), R=st.floats(3.0, 20.0), step=st.floats(0.05, 0.8), seed=st.integers(0, 1000))
def test_cap_auto_is_always_clean_over_staircase_rings(n, R, step, seed):
    from cardiomesh_cli.algorithms.capping import cap_rings

    tube = _stair_tube(n, R, step * R / 10.0, seed)
    assert failures(tube, ["manifold", "oriented", "no_self_intersections"]) == []
    out, report = cap_rings(tube)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert np.array_equal(out.points[:tube.n_points], tube.points)
    for (_l, t, _k, how), z in zip(report, (0.0, 10.0)):
        cap = out.triangles[out.tags == t]
        assert np.allclose(out.points[np.unique(cap)][:, 2], z)     # flat rings: flat caps
        assert how in ("fan", "mesh", "ears")


def test_simple_polygon_and_mmg2d_isolated():
    import time

    from cardiomesh_cli.algorithms import capping
    from cardiomesh_cli.kernels.parallel import ChildCrashed, run_isolated

    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)
    assert capping.simple_polygon(square) and not capping.simple_polygon(bowtie)
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    assert capping.simple_polygon(np.c_[np.cos(th), np.sin(th)] * (1 + 0.01 * (np.arange(2000) % 2))[:, None])
    # MMG2D on a polygon that crosses itself ran for ever: the forked child is stopped at the alarm
    t = time.perf_counter()
    capping.MMG2D_TIMEOUT, old = 2, capping.MMG2D_TIMEOUT
    try:
        try:
            res = run_isolated(capping._mmg2d, np.array([[0, 0], [4, 4], [4, 0], [0, 4], [-1, 2]], float), 0.5)
        except ChildCrashed:
            res = None
    finally:
        capping.MMG2D_TIMEOUT = old
    assert res is None or len(res[1]) > 0
    assert time.perf_counter() - t < 20


def test_cap_falls_back_to_ears_then_to_the_folded_fan(monkeypatch, cli, tmp_path):
    from cardiomesh_cli.algorithms import capping
    from cardiomesh_cli.io import write_mesh

    _full, wall = _open_cavity()
    monkeypatch.setattr(capping, "_mesh_cap", lambda *a: None)     # MMG2D failing
    out, report = capping.cap_rings(wall)
    assert "ears" in [how for *_, how in report]
    assert out.n_points == wall.n_points + sum(1 for *_, how in report if how == "fan")
    assert failures(out, CLEAN) == []
    # a ring that crosses itself seen along its normal: neither meshed nor clipped; the fan, said
    P, T = _stair_tube(12, 5.0, 0.5, 1).points, _stair_tube(12, 5.0, 0.5, 1).triangles
    top = P[:, 2] > 5
    i0, i1 = np.flatnonzero(top)[[2, 5]]
    P = P.copy()
    P[[i0, i1]] = P[[i1, i0]]                    # two ring points swapped: the ring crosses itself
    src = tmp_path / "crossed.vtp"
    write_mesh(Surface(P, T, np.ones(len(T), np.int32)), src)
    r = cli("cap", src, "-o", tmp_path / "c.vtp")
    assert r.code == 0 and "error:" not in r.err, r.err
    assert r.err.count("warning:") == 1 and "R2" in r.err and "folds" in r.err and "crosses itself" in r.err
