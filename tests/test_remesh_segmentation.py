"""Remeshing segmentation-like surfaces: the package sample seg-lv-cavity (a voxel
staircase wall closed by two planar valve caps with jagged borders), made small so
that the tests stay fast, at 10 and 5 Taubin passes, and a staircased lv-wall (a thin
base band between two rounded 90° creases).  The figures asked of the remesher at
size h: ≥ 99 % of the edges in [h/2, 2h], worst triangle ≥ 0.3, per-tag area kept,
no tag with more than 1.5× the triangles its area and h ask for."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.algorithms.remeshing import (STAIRCASE_SIGN_CHANGE_FRACTION, crease_edges, remesh_surface,
                                   staircase_fraction)
from cardiomesh_cli.samples import generate
from cardiomesh_cli.samples.segmentation import AORTIC_CAP, CAVITY_WALL, MITRAL_CAP

CAPS = (MITRAL_CAP, AORTIC_CAP)
#: a small cavity (about 5,900 triangles at the default 1 mm voxel and 10 Taubin passes)
SMALL = dict(semi_axis_x=12.0, semi_axis_y=10.0, semi_axis_z=18.0)


@pytest.fixture(scope="module")
def cavity():
    return generate("seg-lv-cavity", **SMALL)


@pytest.fixture(scope="module")
def smooth_reference():
    """The same cavity smoothed until the staircase is gone (staircase fraction 0): a
    remesher that follows the shape and not the voxel steps loses the steps' area, so
    wall areas are compared with this surface."""
    return generate("seg-lv-cavity", smoothing=100, **SMALL)


def tag_areas(s: Surface) -> dict[int, float]:
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


def asked_triangles(area: float, h: float) -> float:
    return area / (np.sqrt(3.0) / 4.0 * h * h)


def chord_loss(s: Surface, cap: int, h: float) -> float:
    """The share of a round cap's area that a border of chords of length h loses by
    geometry alone (a regular N-gon, N = perimeter / h: (2π/N)² / 6).  Below 0.5 % for
    every cap here except the small cavity's aortic cap at h = 2.5 (a 17-gon: 2.3 %),
    which this adds to the 2 % asked for."""
    info = topology.edge_info(s.triangles[s.tags == cap])
    e = info.edges[info.counts == 1]
    n = np.linalg.norm(s.points[e[:, 0]] - s.points[e[:, 1]], axis=1).sum() / h
    loss = (2 * np.pi / n) ** 2 / 6
    return loss if loss > 0.005 else 0.0


@pytest.mark.parametrize("h", [1.0, 1.5, 2.5])
def test_remesh_segmentation_like_meets_the_figures(cavity, smooth_reference, h):
    out = remesh_surface(cavity, h)
    L = quality.edge_lengths(out.points, out.triangles)
    assert np.mean((L >= 0.5 * h) & (L <= 2.0 * h)) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    before, after, ref = tag_areas(cavity), tag_areas(out), tag_areas(smooth_reference)
    assert set(after) == {CAVITY_WALL, *CAPS}
    for cap in CAPS:
        assert abs(after[cap] / before[cap] - 1) < 0.02 + chord_loss(cavity, cap, h), cap
    assert abs(after[CAVITY_WALL] / ref[CAVITY_WALL] - 1) < 0.02
    for t, a in after.items():
        n = int((out.tags == t).sum())
        assert 0.5 * asked_triangles(a, h) <= n <= 1.5 * asked_triangles(a, h), (t, n, asked_triangles(a, h))
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    assert topology.signed_volume(out.points, out.triangles) > 0


def edge_share_in_range(s: Surface, h: float) -> float:
    L = quality.edge_lengths(s.points, s.triangles)
    return float(np.mean((L >= 0.5 * h) & (L <= 2.0 * h)))


def assert_counts(out: Surface, h: float, tags=None):
    for t, a in tag_areas(out).items():
        if tags is not None and t not in tags:
            continue
        n = int((out.tags == t).sum())
        assert 0.5 * asked_triangles(a, h) <= n <= 1.5 * asked_triangles(a, h), (t, n, asked_triangles(a, h))


@pytest.mark.parametrize("h", [1.0, 1.5])
def test_remesh_less_smoothed_staircase(smooth_reference, h):
    """5 Taubin passes leave more of the staircase (before the feature-keeping
    pre-smoothing: worst triangle 0.078 at 1.5)."""
    cavity5 = generate("seg-lv-cavity", smoothing=5, **SMALL)
    out = remesh_surface(cavity5, h)
    assert edge_share_in_range(out, h) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    before, after, ref = tag_areas(cavity5), tag_areas(out), tag_areas(smooth_reference)
    for cap in CAPS:
        assert abs(after[cap] / before[cap] - 1) < 0.02, cap
    assert abs(after[CAVITY_WALL] / ref[CAVITY_WALL] - 1) < 0.02
    assert_counts(out, h)


@pytest.mark.parametrize("h", [1.0, 1.2])
def test_remesh_staircased_wall_with_a_thin_band(h):
    """lv-wall as a 1 mm segmentation gives it: the 4 mm base band lies between two
    creases the voxels and the smoothing rounded, its borders zig-zag along the voxel
    faces.  Before the feature-keeping pre-smoothing: 96.6 % of the edges in range,
    worst triangle 0.18, the band 1.83× the triangles asked for.  Areas are measured
    against the parametric surface the staircase was made from (the truth: a staircase's
    risers are not surface, and its rounded creases have lost some of the band).  At 1.2
    MMG left a cap of quality 0.003 where the band's border meets an endocardial ridge
    (sliver_cleanup's cap flip mends it: 0.478)."""
    from cardiomesh_cli import samples

    truth = tag_areas(samples.generate("lv-wall"))
    wall = generate("lv-wall", staircase=1.0)
    out = remesh_surface(wall, h)
    assert edge_share_in_range(out, h) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    assert_counts(out, h)
    after = tag_areas(out)
    for t in (6, 7):    # endocardium, epicardium (measured -0.1 %, +0.2 %)
        assert abs(after[t] / truth[t] - 1) < 0.01, t
    # the base band: its creases rebuilt before the pre-smoothing (measured +2.2 %; before
    # the rebuild -10 %, the staircase input itself -2.9 %): a 4 mm band whose borders are
    # each 0.05 mm off already changes by 2.5 %.  Its endocardial border lies 0.10 mm inside
    # the cavity, where the staircase's endocardium lies (0.08-0.12 mm inside it over the
    # 10 mm above the base: the voxels' quantisation, the base plane on voxel centres)
    assert abs(after[5] / truth[5] - 1) < 0.025
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()


#: a small biv-wall (about 22,000 triangles staircased at 1 mm), its 3.5 mm RV wall kept
SMALL_BIV = dict(lv_radius_x=15.0, lv_radius_y=14.0, lv_radius_z=30.0, rv_offset_x=7.0, rv_radius_x=21.0,
                 rv_radius_y=16.0, rv_radius_z=28.0, base_z=7.0)


def test_remesh_staircased_biv_wall_keeps_the_base_band():
    """The staircased biv-wall: the base band (tag 2) is 3.5 mm wide over the RV.  Measured
    at 1.5 against the parametric surface: band -9.0 % before its creases were rebuilt,
    +2.3 % after; epicardium -0.2 %, LV endocardium -1.0 %.  The RV endocardium loses the
    tips of its crescent, which 1 mm voxels cannot hold (the staircase input -3.4 %, the
    remeshed -6.9 %); rebuilt (STAIRCASE_TIPS) as one clean ridge per tip line, -2.3 %."""
    from cardiomesh_cli import samples

    h = 1.5
    truth = tag_areas(samples.generate("biv-wall", **SMALL_BIV))
    wall = generate("biv-wall", staircase=1.0, **SMALL_BIV)
    out = remesh_surface(wall, h)
    assert edge_share_in_range(out, h) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    assert_counts(out, h)
    after = tag_areas(out)
    assert abs(after[1] / truth[1] - 1) < 0.01        # measured -0.2 %
    assert abs(after[3] / truth[3] - 1) < 0.015       # measured -1.0 %
    assert abs(after[2] / truth[2] - 1) < 0.025       # measured +2.3 %
    assert after[4] / truth[4] - 1 > -0.03            # measured -2.3 % (the staircase -3.5 %; -6.9 % unrebuilt)
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()


def test_tip_rebuild_reopens_the_rv_crescent_tips_only():
    """The RV cavity of the staircased biv-wall narrows to a wedge at its two tips; 1 mm
    voxels end it early with a rounded end.  Rebuilt after the first 5 pre-smoothing passes
    (kernels.feature_smoothing.reopen_thin_tips, in remesh_surface: see STAIRCASE_TIPS):
    measured on this small biv-wall, RV endocardium -4.5 -> -1.0 % against the parametric
    surface; nothing else moves, and no triangle turns over.  The tip comes back as one
    clean curve per tip line (here the crescent's U round the RV apex, from one border of
    the base band to the other): no branch, two ends, each on the band's border (every end
    and branch point of a ridge is a corner MMG keeps; the crest points alone came in 16
    pieces with 14 branch points).  Surfaces without a thin wedge gap (lv-wall,
    seg-lv-cavity) come back as they were."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels.feature_smoothing import (feature_classes, reopen_thin_tips,
                                                          sharpen_planar_creases, smooth_keeping_features)

    truth = tag_areas(samples.generate("biv-wall", **SMALL_BIV))
    wall = generate("biv-wall", staircase=1.0, **SMALL_BIV)
    V, G = sharpen_planar_creases(wall.points, wall.triangles, wall.tags)
    V = smooth_keeping_features(V, wall.triangles, G, 5)
    V2, tips = reopen_thin_tips(V, wall.triangles, G)
    before, after = tag_areas(Surface(V, wall.triangles, G)), tag_areas(Surface(V2, wall.triangles, G))
    assert before[4] / truth[4] - 1 < -0.04
    assert after[4] / truth[4] - 1 > -0.02
    moved = np.flatnonzero(np.linalg.norm(V2 - V, axis=1) > 0)
    assert len(moved) and len(tips) >= 20
    deg = np.bincount(tips.ravel(), minlength=len(V))
    assert deg.max() == 2 and (deg == 1).sum() == 2
    cls, _, _ = feature_classes(len(V), wall.triangles, G)
    assert (cls[deg == 1] > 0).all()                  # the ends on the base band's border
    assert set(np.unique(G[np.isin(wall.triangles, moved).any(1)]).tolist()) == {4}
    for t in (1, 2, 3):
        assert after[t] == before[t], t
    n0 = topology.triangle_normals(V, wall.triangles)
    assert (np.einsum("ij,ij->i", topology.triangle_normals(V2, wall.triangles), n0) > 0).all()
    for s in (generate("lv-wall", staircase=1.0), generate("seg-lv-cavity", **SMALL)):
        P, E = reopen_thin_tips(s.points, s.triangles, s.tags)
        assert np.array_equal(P, s.points) and len(E) == 0


def test_tip_rebuild_reopens_a_thin_cavitys_own_tips():
    """The RV cavity's own surface (biv-rv-endo: its normals point out of the blood) is a thin
    blade at the crescent's tips, not a gap: the two sheets face away from each other.  Its
    voxels end it as early, and the rebuild now reopens it too (feature_smoothing.TIP_BLADES):
    measured on this small RV cavity on 1 mm voxels, against the parametric surface, the
    rebuild -5.7 -> -3.9 % and the remesh at 1.5 -8.4 -> -6.2 % (at 3: -10.6 -> -6.6 %); one
    curve per tip line, no triangle turned over, the cap (another tag) untouched."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels import feature_smoothing as FS

    truth = tag_areas(samples.generate("biv-rv-endo", **SMALL_BIV))
    cav = generate("biv-rv-endo", staircase=1.0, **SMALL_BIV)
    V = FS.smooth_keeping_features(cav.points, cav.triangles, cav.tags, 5)
    V2, tips = FS.reopen_thin_tips(V, cav.triangles, cav.tags)
    rebuilt = tag_areas(Surface(V2, cav.triangles, cav.tags))
    deg = np.bincount(tips.ravel(), minlength=len(V))
    assert len(tips) >= 20 and deg.max() == 2
    moved = np.flatnonzero(np.linalg.norm(V2 - V, axis=1) > 0)
    assert set(np.unique(cav.tags[np.isin(cav.triangles, moved).any(1)]).tolist()) == {4}
    n0 = topology.triangle_normals(V, cav.triangles)
    assert (np.einsum("ij,ij->i", topology.triangle_normals(V2, cav.triangles), n0) > 0).all()
    out = remesh_surface(cav, 1.5)
    old = FS.TIP_BLADES
    try:
        FS.TIP_BLADES = False
        P, E = FS.reopen_thin_tips(V, cav.triangles, cav.tags)
        assert len(E) == 0 and np.array_equal(P, V)       # a gap's test alone finds no tip here
        plain = tag_areas(remesh_surface(cav, 1.5))
    finally:
        FS.TIP_BLADES = old
    assert rebuilt[4] / truth[4] - 1 > -0.045            # measured -3.9 % (-5.7 % unrebuilt)
    a, b = tag_areas(out)[4] / truth[4] - 1, plain[4] / truth[4] - 1
    assert a > -0.07 and a - b > 0.015, (a, b)          # measured -6.2 % against -8.4 %
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3


def test_a_tip_rebuild_that_crosses_is_put_back_there(monkeypatch):
    """The RV cavity on 1 mm voxels: its rebuilt blade tip crossed the other sheet (3 pairs
    right after the rebuild).  The rebuilt points of the crossing triangles go half the way back
    (``_uncross``): 13 of the 254 moved points, each nearer where it was, no crossing, and the
    tip curve whole (every edge kept: no point went all the way back)."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels import feature_smoothing as FS
    from cardiomesh_cli.validate import failures

    s = samples.generate("biv-rv-endo", staircase=1.0)
    V = FS.smooth_keeping_features(s.points, s.triangles, s.tags, 5)
    P, E = FS.reopen_thin_tips(V, s.triangles, s.tags)
    monkeypatch.setattr(FS, "TIP_UNCROSS_ROUNDS", 0)
    P0, E0 = FS.reopen_thin_tips(V, s.triangles, s.tags)
    clean = ["no_self_intersections"]
    assert failures(Surface(P, s.triangles, s.tags), clean) == []
    assert failures(Surface(P0, s.triangles, s.tags), clean) != []
    back = np.linalg.norm(P - P0, axis=1) > 0
    assert 0 < back.sum() <= 30                                       # measured 13
    assert (np.linalg.norm(P - V, axis=1)[back] < np.linalg.norm(P0 - V, axis=1)[back]).all()
    assert np.array_equal(E, E0)


def test_a_tip_curve_follows_its_crest_round_a_bend():
    """A tip line shaped like a U (the RV cavity's two tips meeting at its apex) came back as one
    cheapest mesh path between its two ends, which cut across the sheet between the arms (on
    the staircased RV cavity on 0.8 mm voxels for 88 median edges, kept by MMG as a crease where
    there is none); through waypoints along its crest chain (``TIP_WAYPOINT``) it follows the U."""
    from cardiomesh_cli.kernels import feature_smoothing as FS

    m = 41
    gx, gy = np.meshgrid(np.arange(m, dtype=float), np.arange(m, dtype=float), indexing="ij")
    P = np.c_[gx.ravel(), gy.ravel(), np.zeros(m * m)]
    idx = np.arange(m * m).reshape(m, m)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    edges = topology.edge_info(T).edges
    x, y = P[:, 0], P[:, 1]
    crest = (((x == 14) | (x == 26)) & (y >= 2) & (y <= 38)) | ((y == 2) & (x >= 14) & (x <= 26))
    allowed = np.ones(len(P), bool)
    ptag = np.zeros(len(P), np.int64)
    for wp, follows in ((FS.TIP_WAYPOINT, True), (1e9, False)):
        old = FS.TIP_WAYPOINT
        try:
            FS.TIP_WAYPOINT = wp
            tips = FS._tip_polylines(P.copy(), edges, crest, allowed, ptag, 1.0)
        finally:
            FS.TIP_WAYPOINT = old
        on = crest[np.unique(tips)].mean()
        deg = np.bincount(tips.ravel(), minlength=len(P))
        assert deg.max() == 2 and (deg == 1).sum() == 2
        if follows:
            assert on > 0.95, on                          # along the U
        else:
            assert on < 0.8, on                           # the one cheapest path: across it


def test_sharpening_rebuilds_the_rounded_base_crease_and_leaves_sharp_caps():
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels.feature_smoothing import planar_tags, sharpen_planar_creases

    truth = tag_areas(samples.generate("lv-wall"))
    wall = generate("lv-wall", staircase=1.0)
    spacing = float(np.median(quality.edge_lengths(wall.points, wall.triangles)))
    planes = planar_tags(wall.points, wall.triangles, wall.tags, spacing)
    assert set(planes) == {5}                         # the base, not the walls
    n, d = planes[5]
    assert abs(abs(n[0]) - 1) < 1e-3 and abs(abs(d) - 6.0) < 0.1     # the plane x = -6
    V, G = sharpen_planar_creases(wall.points, wall.triangles, wall.tags)
    before = tag_areas(wall)
    after = tag_areas(Surface(V, wall.triangles, G))
    assert before[5] / truth[5] - 1 < -0.025          # the rounded creases lost the band's area
    assert abs(after[5] / truth[5] - 1) < 0.035       # rebuilt (measured +2.9 %)
    ids = np.unique(wall.triangles[G == 5])
    # the band and its borders in its plane (but the few points that would have turned a triangle over)
    assert np.mean(np.abs(V[ids] @ n - d) < 0.05 * spacing) > 0.9
    n0 = topology.vertex_normals(wall.points, wall.triangles)[wall.triangles].sum(1)
    assert (np.einsum("ij,ij->i", topology.triangle_normals(V, wall.triangles), n0) > 0).all()
    # seg-lv-cavity's caps meet the wall at a sharp crease already: left where they are
    cavity = generate("seg-lv-cavity", **SMALL)
    V, G = sharpen_planar_creases(cavity.points, cavity.triangles, cavity.tags)
    a0, a1 = tag_areas(cavity), tag_areas(Surface(V, cavity.triangles, G))
    for cap in CAPS:
        assert abs(a1[cap] / a0[cap] - 1) < 0.005, cap


def test_sharpening_never_shrinks_a_planar_tag(monkeypatch):
    """The lv-endo sample's 157 mm² cap staircased on 1.5 mm voxels: the cavity is small (8 mm
    radius), so the wall's tangent plane a few voxels from the cap is tilted by the wall's own
    curvature, and the line where it meets the cap's plane lay inside the cap: the rebuild took
    the cap from 151 to 120 mm² (-21 %), and every remesh kept the loss (-19 % at sizes 1.2 to 4).
    A rebuild gives a planar tag back the rim a rounded crease took; one that shrinks it is put
    back.  Where it rebuilds (the same cavity on 1.3 mm voxels), the cap still grows back."""
    from cardiomesh_cli.kernels import feature_smoothing
    from cardiomesh_cli.kernels.feature_smoothing import sharpen_planar_creases

    truth = tag_areas(generate("lv-endo"))
    for voxel, grows in ((1.5, False), (1.3, True)):
        s = generate("lv-endo", staircase=voxel)
        V, G = sharpen_planar_creases(s.points, s.triangles, s.tags)
        before, after = tag_areas(s), tag_areas(Surface(V, s.triangles, G))
        assert after[101] >= (1 - feature_smoothing.SHARPEN_MAX_LOSS) * before[101]
        if grows:
            assert after[101] > 1.1 * before[101]                          # 136.7 -> 154.2 mm²
            assert abs(after[101] / truth[101] - 1) < 0.03
        else:
            assert abs(after[101] / before[101] - 1) < 0.005               # left as it was
    s = generate("lv-endo", staircase=1.5)
    out = remesh_surface(s, 1.2)
    assert abs(tag_areas(out)[101] / tag_areas(s)[101] - 1) < 0.02         # measured -1.0 % (before -19 %)
    monkeypatch.setattr(feature_smoothing, "SHARPEN_MAX_LOSS", 0.0)
    V, G = sharpen_planar_creases(s.points, s.triangles, s.tags)
    assert tag_areas(Surface(V, s.triangles, G))[101] < 0.85 * tag_areas(s)[101]   # the way before


def test_mmg_defaults_overrefine_the_cap(cavity):
    """What the crease handling fixes: with MMG's defaults the jagged cap borders are
    refined to a tenth of the size and graded into the caps."""
    h = 1.5
    out = remesh_surface(cavity, h, surface_kind="smooth")
    for cap in CAPS:
        assert (out.tags == cap).sum() > 1.5 * asked_triangles(tag_areas(out)[cap], h), cap
    assert quality.edge_lengths(out.points, out.triangles).min() < 0.25 * h


def test_staircase_is_told_from_smooth_surfaces(cavity, smooth_reference):
    from conftest import icosphere, tube

    from cardiomesh_cli import samples

    # the test cavity (10 Taubin passes) is told as a staircase; the raw voxel surface
    # (no smoothing) with a margin of two
    assert staircase_fraction(cavity.points, cavity.triangles) > STAIRCASE_SIGN_CHANGE_FRACTION
    raw = generate("seg-lv-cavity", smoothing=0, **SMALL)
    assert staircase_fraction(raw.points, raw.triangles) > 2 * STAIRCASE_SIGN_CHANGE_FRACTION
    for P, F in (icosphere(10.0, 3), tube(), (smooth_reference.points, smooth_reference.triangles)):
        assert staircase_fraction(P, F) < STAIRCASE_SIGN_CHANGE_FRACTION
    wall = samples.generate("lv-wall")
    assert staircase_fraction(wall.points, wall.triangles) < STAIRCASE_SIGN_CHANGE_FRACTION


def test_a_staircased_tube_along_the_voxel_axis_is_told_as_a_staircase():
    """A vessel along the scanner's axis: its voxel columns are straight, flat between the
    steps, so the curvature changes sign across few of its edges (4.3 % / 3.3 % at 1.2 / 1.8 mm
    voxels, below the 8 % of the first test) and `remesh` took it for a smooth surface: MMG kept
    the ridges, 84.7 % of the edges in [h/2, 2h] at size 2 with three times the triangles asked.
    The second test (the share among the curved edges, and the bent edges) tells it; no
    smooth sample is taken for one."""
    from conftest import icosphere, tube

    from cardiomesh_cli.algorithms.remeshing import staircase_cue
    from cardiomesh_cli import samples

    for voxel in (1.2, 1.8):
        s = samples.generate("tube", staircase=voxel)
        assert staircase_fraction(s.points, s.triangles) < STAIRCASE_SIGN_CHANGE_FRACTION
        stair, why = staircase_cue(s.points, s.triangles)
        assert stair and "bend by more than" in why
    smooth = [icosphere(10.0, 3), tube()] + [(g.points, g.triangles) for g in map(
        samples.generate, ("tube", "lv-wall", "lv-endo", "biv-wall", "biv-rv-endo", "biv-epi"))]
    for P, F in smooth:
        assert not staircase_cue(P, F)[0]
    s = samples.generate("tube", staircase=1.2)
    h = 2.0
    out = remesh_surface(s, h)
    e = topology.edge_info(out.triangles).edges
    L = np.linalg.norm(out.points[e[:, 0]] - out.points[e[:, 1]], axis=1)
    assert np.mean((L >= 0.5 * h) & (L <= 2 * h)) >= 0.99           # measured 99.95 % (before 84.68 %)
    asked = topology.triangle_areas(out.points, out.triangles).sum() / (np.sqrt(3) / 4 * h * h)
    assert len(out.triangles) < 1.5 * asked                          # measured 1.0× (before 3.0×)
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.5


def test_crease_edges_are_the_cap_border_not_the_steps(cavity):
    """The sample's caps meet the wall at shallow creases (their angular radii on the unit
    sphere are 37° and 32°; the borders' median dihedral angles are about 45° for the
    mitral and 36° for the aortic cap).  At 40° the mitral border is a crease as a whole
    (although parts of it are flatter), the aortic border is not (although parts of it
    are sharper), and the staircase steps sharper than 40° inside the tags are not
    either (they are short)."""
    from cardiomesh_cli.algorithms.remeshing import edge_dihedrals

    angle = 40.0
    E = crease_edges(cavity.points, cavity.triangles, cavity.tags, angle, 4.5)
    n = cavity.n_points
    key = lambda e: np.sort(e, 1)[:, 0] * n + np.sort(e, 1)[:, 1]  # noqa: E731

    def border(cap):
        info = topology.edge_info(cavity.triangles[cavity.tags == cap])
        return info.edges[info.counts == 1]

    assert set(key(E).tolist()) == set(key(border(MITRAL_CAP)).tolist())
    # what the rules have to tell apart is there: steps sharper than the angle inside
    # the tags, flatter stretches of the mitral border, sharper ones of the aortic border
    edges, tri2, ang = edge_dihedrals(cavity.points, cavity.triangles)
    ta, tb = cavity.tags[tri2[:, 0]], cavity.tags[tri2[:, 1]]
    assert ((ta == tb) & (ang > angle)).sum() >= 10
    on_mitral = np.isin(key(edges), key(border(MITRAL_CAP)))
    on_aortic = np.isin(key(edges), key(border(AORTIC_CAP)))
    assert (ang[on_mitral] < angle).any() and (ang[on_aortic] > angle).any()


def test_remesh_only_the_cap_keeps_the_wall(cavity):
    h = 1.5
    out = remesh_surface(cavity, h, tags=[MITRAL_CAP])
    for kept in (CAVITY_WALL, AORTIC_CAP):   # the tags not asked for come back unchanged
        t_in = cavity.triangles[cavity.tags == kept]
        t_out = out.triangles[out.tags == kept]
        assert np.array_equal(out.points[t_out], cavity.points[t_in]), kept
    # the cap's border is frozen (so the result conforms with the wall): its area is kept
    assert abs(tag_areas(out)[MITRAL_CAP] / tag_areas(cavity)[MITRAL_CAP] - 1) < 0.005
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()


def test_cli_remesh_says_segmentation(cavity, tmp_path, capsys):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import read_mesh, write_mesh

    src, dst = tmp_path / "cavity.vtp", tmp_path / "out.vtp"
    write_mesh(cavity, src)
    assert main(["remesh", str(src), "-o", str(dst), "--size", "1.5"]) == 0
    assert "segmentation-like" in capsys.readouterr().err
    out = read_mesh(dst)
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    assert main(["remesh", str(src), "-o", str(dst), "--size", "1.5", "--surface-kind", "voxel"]) == 2


def test_feature_smoothing_keeps_caps_planar_and_folds_out(cavity):
    from cardiomesh_cli.kernels.feature_smoothing import smooth_keeping_features
    from cardiomesh_cli.samples.segmentation import _AORTIC, _MITRAL, _plane

    fixed = np.zeros(cavity.n_points, bool)
    fixed[:50] = True
    V = smooth_keeping_features(cavity.points, cavity.triangles, cavity.tags, 30, fixed=fixed)
    assert np.array_equal(V[:50], cavity.points[:50])
    semi = np.array([SMALL["semi_axis_x"], SMALL["semi_axis_y"], SMALL["semi_axis_z"]])
    for cap, (u, c) in ((MITRAL_CAP, _MITRAL), (AORTIC_CAP, _AORTIC)):
        n, d = _plane(u, c, semi)
        ids = np.unique(cavity.triangles[cavity.tags == cap])
        # the cap and its border (smoothed along itself) stay in the valve plane
        assert np.abs(V[ids] @ n - d).max() < 1e-9 * semi.max()
    # the staircase has gone, and no triangle turned over
    assert staircase_fraction(V, cavity.triangles) < STAIRCASE_SIGN_CHANGE_FRACTION
    n0 = topology.triangle_normals(cavity.points, cavity.triangles)
    n1 = topology.triangle_normals(V, cavity.triangles)
    assert (np.einsum("ij,ij->i", n0, n1) > 0).all()


def test_sliver_cleanup_collapses_and_flips_keeping_the_tag_border():
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    k = 8
    P, idx, T, G = _grid(k)
    P[idx[2, 3]] = P[idx[2, 4]] + [0.02, -0.05, 0.0]        # a needle inside tag 1
    P[idx[6, 5]] = P[idx[7, 5]] * 0.5 + P[idx[6, 6]] * 0.5 + [0.0, -0.03, 0.0]   # a flat cap in tag 2
    q0 = quality.triangle_quality(P, T)
    assert q0.min() < 0.1
    V, F, FR = improve_worst(P, T, G, min_quality=0.3, max_length=3.0)
    assert quality.triangle_quality(V, F).min() >= 0.3
    # the tag border x = k/2 and the open boundary are where they were
    on_border = np.isclose(P[:, 0], k / 2)
    for p in P[on_border]:
        assert np.isclose(np.linalg.norm(V - p, axis=1), 0).any()
    area = topology.triangle_areas(V, F)
    for t in (1, 2):
        assert np.isclose(area[FR == t].sum(), k * k / 2)
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()


def test_collapse_short_removes_short_edges_inside_and_along_a_tag_border():
    """``sliver_cleanup.collapse_short``: edges below the length go (one inside a tag, one on the
    tag border, which slides along the border), no triangle falls below the floor, the border
    and the open boundary stay where they were."""
    from cardiomesh_cli.kernels.sliver_cleanup import SHORT_FLOOR, collapse_short

    k = 8
    P, idx, T, G = _grid(k)
    P[idx[2, 3]] = P[idx[2, 3]] * 0.3 + P[idx[2, 4]] * 0.7       # 0.3 long, inside tag 1
    P[idx[4, 3]] = P[idx[4, 3]] * 0.4 + P[idx[4, 4]] * 0.6       # 0.4 long, on the border x = 4
    q0 = quality.triangle_quality(P, T).min()
    V, F, FR, feat = collapse_short(P, T, G, 0.5, max_length=3.0)
    assert len(F) == len(T) - 4                                   # two collapses, two triangles each
    L = quality.edge_lengths(V, F)
    assert L.min() >= 0.5
    assert quality.triangle_quality(V, F).min() >= min(SHORT_FLOOR, q0)
    area = topology.triangle_areas(V, F)
    for t in (1, 2):
        assert np.isclose(area[FR == t].sum(), k * k / 2)       # the border straight, where it was
    outer = (P[:, 0] == 0) | (P[:, 0] == k) | (P[:, 1] == 0) | (P[:, 1] == k)
    for p in P[outer]:
        assert np.isclose(np.linalg.norm(V - p, axis=1), 0).any()
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()
    # good triangles only (the plain grid) and a floor above what any collapse leaves: every
    # edge is below the length, none goes
    P0, _, _, _ = _grid(k)
    V2, F2, _, _ = collapse_short(P0, T, G, 1.1, floor=0.99, max_length=3.0)
    assert len(F2) == len(T)


def test_short_edges_mmg_left_by_zigzag_ridges_are_collapsed(monkeypatch):
    """The staircased RV cavity on 1 mm voxels at size 3: MMG kept the corners of the ridges it
    was given where they zig-zag, and 98.76 % of the edges lay in [h/2, 2h] (short ones, in good
    triangles the quality pass leaves alone).  Collapsed before the quality pass: 99.71 %, the
    worst triangle unchanged (0.798)."""
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    h = 3.0
    s = generate("biv-rv-endo", staircase=1.0)

    def in_range(o):
        L = quality.edge_lengths(o.points, o.triangles)
        return float(np.mean((L >= 0.5 * h) & (L <= 2 * h)))

    out = remesh_surface(s, h)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert in_range(out) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.75
    a0, a1 = tag_areas(s), tag_areas(out)
    assert all(abs(a1[t] / a0[t] - 1) < 0.03 for t in a0)       # measured -2.8 % / +0.3 %
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)
    assert in_range(remesh_surface(s, h)) < 0.99                 # measured 98.76 %


def _grid(k=8):
    x, y = np.meshgrid(np.arange(k + 1.0), np.arange(k + 1.0), indexing="ij")
    P = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    idx = np.arange(P.shape[0]).reshape(k + 1, k + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.vstack([np.c_[a, b, c], np.c_[a, c, d]])
    G = np.where(P[T].mean(1)[:, 0] < k / 2, 1, 2).astype(np.int32)
    return P, idx, T, G


def test_sliver_cleanup_flips_a_cap_on_the_tag_border():
    """A cap whose apex (an end of feature curves: fixed here) lies a hair off the tag border,
    its longest edge on the border: no flip of a free edge (it would invert a triangle),
    collapse or move mends it; the border edge is flipped to the apex (its area, 0.005,
    goes to the other tag)."""
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    P, idx, T, G = _grid()
    apex = idx[3, 4]
    P[apex] = [4.0 - 0.01, 4.5, 0.0]
    fixed = np.zeros(len(P), bool)
    fixed[apex] = True
    assert quality.triangle_quality(P, T).min() < 0.05
    V, F, FR = improve_worst(P, T, G, min_quality=0.3, max_length=3.0, fixed=fixed)
    assert quality.triangle_quality(V, F).min() >= 0.3
    assert np.array_equal(V, P)
    area = topology.triangle_areas(V, F)
    assert abs(area[FR == 1].sum() - 32.0) < 0.01 and abs(area.sum() - 64.0) < 1e-9
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()


def test_sliver_cleanup_merges_twin_points_of_two_feature_curves():
    """A crease (given as feature edges along x = 3) whose point is pulled 0.05 from the tag
    border x = 4: the two needles between them go by merging that point into the border's
    (before, only points 1 % of the triangle's longest edge apart were twins: 0.09 left)."""
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    P, idx, T, G = _grid()
    feat = np.c_[idx[3, :-1], idx[3, 1:]]
    P[idx[3, 4]] = [4.0 - 0.05, 4.0, 0.0]
    assert quality.triangle_quality(P, T).min() < 0.1
    V, F, FR = improve_worst(P, T, G, min_quality=0.3, max_length=3.0, feature_edges=feat)
    assert quality.triangle_quality(V, F).min() >= 0.4
    assert len(V) == len(P) - 1
    area = topology.triangle_areas(V, F)
    assert np.isclose(area[FR == 1].sum(), 32.0) and np.isclose(area[FR == 2].sum(), 32.0)
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()



def test_sliver_cleanup_merges_the_twin_ends_of_two_feature_curves(monkeypatch):
    """Two creases inside a tag that end 0.05 apart (the rebuilt tips of the staircased RV
    cavity left such pairs: worst triangle 0.044 on biv-rv-endo on 1.2 mm voxels at 1.5): an
    end of a curve was fixed, so nothing mended the needles between them; now the one end
    merges into the other and the two curves are one."""
    from cardiomesh_cli.kernels import sliver_cleanup
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    P, idx, T, _G = _grid()
    G = np.ones(len(T), np.int32)
    feat = np.array([[idx[1, 4], idx[2, 4]], [idx[2, 4], idx[3, 4]],
                     [idx[4, 4], idx[5, 4]], [idx[5, 4], idx[6, 4]]])
    P[idx[4, 4]] = P[idx[3, 4]] + [0.05, 0.0, 0.0]
    assert quality.triangle_quality(P, T).min() < 0.05
    V, F, FR = improve_worst(P, T, G, min_quality=0.3, max_length=3.0, feature_edges=feat)
    assert quality.triangle_quality(V, F).min() >= 0.3
    assert len(V) <= len(P) - 1
    assert np.isclose(topology.triangle_areas(V, F).sum(), 64.0)
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()
    # without the ends as twins, the needles stay
    monkeypatch.setattr(sliver_cleanup, "_movable_degree", lambda m, v: 0)
    V2, F2, _ = improve_worst(P, T, G, min_quality=0.3, max_length=3.0, feature_edges=feat)
    assert quality.triangle_quality(V2, F2).min() < 0.3


def test_sliver_cleanup_shortens_a_curve_whose_last_edge_is_a_hair(monkeypatch):
    """The RV cavity staircased on 1.2 mm voxels at 1.5: a crease ending in a 0.23 mm edge beside
    a point of three triangles (145°); an end of a curve was fixed, and the needles there stayed
    (worst 0.174).  The end now collapses along that edge (``END_RATIO``), the curve one edge
    shorter."""
    # (the corner merge, ``CORNER_RATIO``, mends it too from the other end of that edge: both off)
    _assert_rule_mends(monkeypatch, "biv-rv-endo", 1.2, 1.5, {"END_RATIO": 0.0, "CORNER_RATIO": 0.0},
                       0.45)   # measured 0.495 / 0.174


def _as_found(monkeypatch):
    """The thin tips rebuilt as before the blades' tips, the waypoints along the crest and the
    rebuild's own crossing test (``feature_smoothing.TIP_BLADES``, ``TIP_WAYPOINT``,
    ``TIP_UNCROSS_ROUNDS``), the sharp networks inside the tags kept as creases
    (``remeshing.CREASE_MAX_BRANCHING``) and no short edge collapsed before the quality pass
    (``remeshing.STAIRCASE_SHORT_COLLAPSE``): the surfaces some of the rules were found on,
    which these mend before the rules are needed."""
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.kernels import feature_smoothing

    monkeypatch.setattr(feature_smoothing, "TIP_BLADES", False)
    monkeypatch.setattr(feature_smoothing, "TIP_WAYPOINT", 1e9)
    monkeypatch.setattr(feature_smoothing, "TIP_UNCROSS_ROUNDS", 0)
    monkeypatch.setattr(remeshing, "CREASE_MAX_BRANCHING", 0.0)
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)


def _assert_rule_mends(monkeypatch, name, voxel, h, off: dict, floor):
    """``name`` staircased on ``voxel`` mm voxels, remeshed at ``h``: valid, worst triangle at
    least ``floor``; with the ``sliver_cleanup`` constants ``off`` set so (the rule switched off)
    below 0.3, and the tag areas as with it (within 0.2 %; the thin RV crescent's own -3 / +3 %
    against the staircase are the same either way).  The thin tips are rebuilt, and the creases
    found, as when the rules were found (``_as_found``)."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels import sliver_cleanup
    from cardiomesh_cli.validate import failures

    _as_found(monkeypatch)
    s = samples.generate(name, staircase=voxel)
    out = remesh_surface(s, h)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert quality.triangle_quality(out.points, out.triangles).min() >= floor
    for constant, value in off.items():
        monkeypatch.setattr(sliver_cleanup, constant, value)
    out0 = remesh_surface(s, h)
    assert quality.triangle_quality(out0.points, out0.triangles).min() < 0.3
    a, a0 = tag_areas(out), tag_areas(out0)
    assert all(abs(a[t] / a0[t] - 1) < 0.002 for t in a0)


#: a patch of the 1.2 mm staircased biv-wall remeshed at size 3 (MMG's output, before the
#: cleanup; centred): where the 3.5 mm base band (tag 2) narrows at the septum, a 0.37 mm edge
#: whose collapse the link condition refused: the point opposite it has three triangles folded
#: back over the edge (a dihedral of 161 degrees), their third point a common neighbour of both ends
POCKET_POINTS = np.array([
    [-4.085, -2.016, -1.443], [-3.579, -2.346, 1.101], [-2.558, 2.073, 1.177],
    [-1.595, -0.643, -4.251], [-0.926, -0.663, -1.233], [-0.127, -0.412, 0.745],
    [-0.124, 0.953, 1.113], [-1.836, -1.403, 1.011], [0.538, -0.455, 0.941],
    [1.649, 0.138, 0.837], [1.234, 0.137, -3.361], [2.056, 0.077, -0.757],
    [3.627, 0.005, 1.181], [3.733, 2.5, 1.231], [4.139, 0.232, -2.961],
    [4.503, 0.197, -0.627], [0.269, 2.866, 1.033], [-4.578, 0.05, 1.137],
    [-2.18, -0.203, 1.199], [0.066, -0.57, 1.016], [-0.226, -0.516, 0.911],
])
POCKET_TRIANGLES = np.array([
    [19, 8, 6], [20, 5, 6], [20, 8, 19], [5, 20, 7], [12, 13, 9], [18, 19, 6],
    [2, 18, 6], [2, 17, 18], [6, 16, 2], [9, 11, 12], [12, 11, 15], [20, 6, 8],
    [9, 6, 5], [5, 7, 4], [20, 19, 7], [4, 7, 0], [5, 11, 9], [4, 11, 5],
    [10, 14, 11], [14, 15, 11], [10, 11, 4], [3, 4, 0], [3, 10, 4], [9, 13, 16],
    [16, 6, 9], [18, 1, 7], [18, 17, 1], [18, 7, 19], [0, 7, 1],
])
POCKET_TAGS = np.array([2, 2, 2, 2, 2, 2, 2, 2, 2, 3, 3, 2, 2, 3, 2, 3, 3, 3, 3, 3, 3, 3, 3, 2, 2, 2, 2, 2, 3])
POCKET_FEATURES = np.array([[1, 7], [5, 7], [5, 9], [9, 12]])


def test_sliver_cleanup_collapses_an_edge_beside_a_folded_pocket(monkeypatch):
    """The worst triangle (0.299) of the 1.2 mm biv-wall at size 3: its short edge collapses
    together with the valence-3 pocket beside it (one operation: 0.70); without it the
    cleanup stops at 0.41 (flip and move together get that far; 0.299 without them too)."""
    from cardiomesh_cli.kernels import sliver_cleanup
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    P, T, G = POCKET_POINTS, POCKET_TRIANGLES, POCKET_TAGS
    assert quality.triangle_quality(P, T).min() < 0.15
    V, F, FR = improve_worst(P, T, G, min_quality=0.4, feature_edges=POCKET_FEATURES, max_length=6.0)
    assert quality.triangle_quality(V, F).min() >= 0.65
    # the patch's open rim is fixed: its points are all still there, where they were
    info0 = topology.edge_info(T)
    rim = np.unique(info0.edges[info0.counts == 1])
    for p in P[rim]:
        assert np.isclose(np.linalg.norm(V - p, axis=1), 0).any()
    info = topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()
    assert (info.counts == 1).sum() == (info0.counts == 1).sum()
    a0, a1 = topology.triangle_areas(P, T), topology.triangle_areas(V, F)
    assert abs(a1[FR == 3].sum() / a0[G == 3].sum() - 1) < 0.01
    # the band loses at most twice the pocket's area: the pocket, and the band it was folded
    # back over (1.8 mm² here: 0.14 % of the whole band; every other tag is unchanged)
    interior = np.setdiff1d(np.arange(len(P)), rim)
    pocket = interior[np.bincount(T.ravel(), minlength=len(P))[interior] == 3]
    assert len(pocket) == 1
    lost = a0[G == 2].sum() - a1[FR == 2].sum()
    assert 0 <= lost <= 2 * a0[(T == pocket[0]).any(1)].sum()
    monkeypatch.setattr(sliver_cleanup, "_collapse_pocket", lambda *a: False)
    V, F, FR = improve_worst(P, T, G, min_quality=0.4, feature_edges=POCKET_FEATURES, max_length=6.0)
    assert quality.triangle_quality(V, F).min() < 0.5
    monkeypatch.setattr(sliver_cleanup, "_try_flip_relax", lambda *a: False)
    V, F, FR = improve_worst(P, T, G, min_quality=0.4, feature_edges=POCKET_FEATURES, max_length=6.0)
    assert quality.triangle_quality(V, F).min() < 0.3


# the 3 mm around the worst triangle (0.635) the quality pass left on the parametric biv-wall
# at size 1.0 (``samples.generate("biv-wall")``, MMG's output before the pass): an obtuse
# triangle at the base crease, its apex of valence 5 beside a point of valence 8
CREASE_POINTS = np.array([
    [-7.179920385613521, -15.925866275811632, 12.0],
    [-9.810619226670216, -14.6122330894105, 12.0],
    [-5.639291775914085, -16.472355070621745, 12.000000000000014],
    [-8.521091106288619, -15.320718571355213, 12.0],
    [-9.903901678350643, -14.850423188869918, 9.592447833215502],
    [-5.330366703973947, -17.568310562097516, 12.000000000000057],
    [-6.381713654766212, -17.384922427016132, 11.999999999999957],
    [-8.559499263217639, -16.639620163728154, 11.99999999999995],
    [-10.761112169923924, -17.795654052213813, 11.99999999999995],
    [-9.388105437461624, -16.186498841961228, 12.000000000000007],
    [-9.443342560769283, -15.021266785934342, 10.442506352884351],
    [-7.529403699467373, -15.865836618863643, 11.290372745236162],
    [-6.663331640118287, -16.217081043316174, 11.225705212203579],
    [-5.6820842305810935, -16.540973338030675, 11.291840950209377],
    [-10.313339713866704, -14.499349207142334, 10.437808376382549],
    [-5.907356732006075, -18.605106520310123, 11.999999999999915],
    [-9.97013340084804, -18.440048093076115, 11.999999999999957],
    [-11.180144818386577, -15.898086586992413, 12.000000000000036],
    [-7.856453228097564, -15.636481017277907, 12.0],
    [-9.197432639291975, -15.249275230120334, 9.626201905066146],
    [-8.521949303605524, -15.641885245273217, 9.18737756740154],
    [-9.172856353105793, -14.979202973347064, 12.0],
    [-6.659504230617369, -16.42288571851315, 9.301074927951973],
    [-6.415519765170952, -16.215676414116984, 12.000000000000007],
    [-8.181613869950699, -15.573514531118759, 11.289068801503227],
    [-10.79196827434734, -14.083634121798298, 11.216792685576237],
    [-8.061972119542375, -18.58973482068604, 12.000000000000028],
    [-7.629841448123482, -17.402562178890637, 11.999999999999943],
    [-10.468216784172416, -16.671148302697517, 11.99999999999995],
    [-7.722130794495325, -15.95200774790753, 9.779250715444022],
    [-8.53979689505783, -15.510822179281796, 10.349000565276647],
    [-7.103628595700325, -16.13808042184918, 10.431273157393981],
    [-7.840438046510982, -15.805452048244966, 10.645877524780985],
    [-6.124438636155027, -16.49647021998873, 10.412955778849927],
    [-7.558782039401038, -16.126067441487677, 8.687622209477922],
    [-6.999474485766601, -18.29498944082971, 11.99999999999995],
    [-9.490910293594773, -17.43216174210937, 11.99999999999995],
    [-4.85222056912697, -16.696068119979472, 12.000000000000036],
    [-5.197695254738047, -16.772511999965452, 10.475128376241472],
    [-10.433211177284502, -14.219960606125445, 12.0],
    [-7.840759190081016, -16.222509704740908, 11.99999999999995],
    [-9.808855564484038, -14.697033341289368, 11.353006096098106],
    [-10.159682166301254, -15.50757972889705, 11.999999999999957],
    [-10.919998476287502, -14.794602258559577, 12.000000000000007],
    [-8.963063261077433, -15.18490992044856, 11.266996695620314],
    [-7.112294323398629, -16.600902800455618, 11.999999999999957],
    [-9.062335773746632, -18.56814626009968, 11.999999999999957],
    [-8.614084053258864, -17.699250965479976, 12.000000000000036],
])
CREASE_TRIANGLES = np.array([
    [45, 0, 40], [19, 30, 20], [4, 10, 19], [32, 31, 29], [23, 2, 13], [2, 6, 5], [46, 36, 16], [7, 36, 47],
    [27, 26, 35], [42, 9, 21], [3, 44, 21], [30, 24, 32], [11, 12, 31], [18, 0, 11], [12, 23, 13], [33, 13, 38],
    [27, 35, 6], [14, 41, 10], [10, 41, 44], [18, 40, 0], [36, 8, 16], [17, 28, 42], [3, 18, 24], [19, 10, 30],
    [12, 33, 31], [0, 23, 12], [9, 7, 3], [11, 32, 24], [2, 37, 13], [25, 41, 14], [2, 23, 6], [25, 39, 41],
    [44, 41, 21], [6, 35, 15], [27, 47, 26], [7, 47, 27], [45, 40, 27], [9, 36, 7], [28, 9, 42], [28, 36, 9],
    [40, 3, 7], [28, 8, 36], [4, 14, 10], [34, 29, 22], [44, 3, 24], [44, 24, 30], [29, 31, 22], [0, 12, 11],
    [11, 31, 32], [12, 13, 33], [31, 33, 22], [10, 44, 30], [34, 20, 29], [41, 1, 21], [6, 45, 27], [41, 39, 1],
    [18, 11, 24], [30, 29, 20], [18, 3, 40], [30, 32, 29], [27, 40, 7], [6, 23, 45], [17, 42, 43], [1, 42, 21],
    [39, 43, 1], [43, 42, 1], [23, 0, 45], [47, 46, 26], [47, 36, 46], [21, 9, 3],
])
CREASE_TAGS = np.array([
    2, 3, 3, 3, 3, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 2, 3, 3, 2, 2, 2, 3, 3, 3, 3, 2, 3, 3, 3,
    2, 3, 3, 2, 2, 2, 2, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 2, 3, 3, 3, 2, 3,
    2, 2, 2, 2, 2, 2, 2, 2, 2, 2,
])
CREASE_FEATURES = np.array([[0, 18], [0, 23], [1, 21], [1, 39], [2, 23], [2, 37], [3, 18], [3, 21]], np.int64).reshape(-1, 2)


def _tag_border_edges(F, FR) -> np.ndarray:
    """(k, 2) the edges whose two triangles have different tags."""
    e = topology.edge_info(F)
    two = np.flatnonzero(e.counts == 2)
    order = np.argsort(e.halfedge_edge, kind="stable")
    start = np.r_[0, np.cumsum(e.counts)[:-1]]
    t1, t2 = order[start[two]] // 3, order[start[two] + 1] // 3
    return e.edges[two[FR[t1] != FR[t2]]]


def test_sliver_cleanup_moves_to_ideal_points_and_flips_with_a_move():
    """On the biv-wall's crease patch the neighbours' mean and the plain flip leave the
    worst triangle at 0.635; the ideal-point moves raise it to 0.69, and a flip accepted
    together with the moves of its four points to 0.80 (the pass's 0.8 target), with the
    crease and tag border kept (tag areas within 0.1 %, nothing on the open rim moves)."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    P, T, G, fe = CREASE_POINTS, CREASE_TRIANGLES, CREASE_TAGS, CREASE_FEATURES

    def run():
        V, F, FR = S.improve_worst(P, T, G, min_quality=0.8, feature_edges=fe, max_length=2.0)
        return V, F, FR, quality.triangle_quality(V, F).min()

    V, F, FR, q = run()
    assert quality.triangle_quality(P, T).min() < 0.62 and q >= 0.8
    info0, info = topology.edge_info(T), topology.edge_info(F)
    assert not info.inconsistent.any() and (info.counts <= 2).all()
    assert (info.counts == 1).sum() == (info0.counts == 1).sum()
    for p in P[np.unique(info0.edges[info0.counts == 1])]:
        assert np.isclose(np.linalg.norm(V - p, axis=1), 0).any()
    a0, a1 = topology.triangle_areas(P, T), topology.triangle_areas(V, F)
    for g in (2, 3):
        assert abs(a1[FR == g].sum() / a0[G == g].sum() - 1) < 1e-3
    # the tag border keeps its length (its points slide along it only)
    def border_length(X, F, FR):
        b = _tag_border_edges(F, FR)
        return np.linalg.norm(X[b[:, 0]] - X[b[:, 1]], axis=1).sum()
    assert abs(border_length(V, F, FR) / border_length(P, T, G) - 1) < 1e-3
    flip_relax, targets = S._try_flip_relax, S._free_targets
    try:
        S._try_flip_relax = lambda *a: False
        q_moves = run()[3]
        S._free_targets = lambda m, v, rows, moved=None: targets(m, v, rows, moved)[:1]   # the mean only
        q_mean = run()[3]
    finally:
        S._try_flip_relax, S._free_targets = flip_relax, targets
    assert 0.66 < q_moves < 0.75 and q_mean < 0.66


def test_sliver_cleanup_never_ends_worse_than_its_first_stage(monkeypatch):
    """The pass mends every triangle below its first stage (0.7) before it raises them to the
    target asked: the worst triangle at 0.8 is never below the one at 0.7 (one pass straight
    to 0.8 left 0.591 on the 1 mm staircased biv-wall at size 1.5 where 0.7 left 0.657)."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    assert S._stages(0.8) == [0.7, 0.8] and S._stages(0.7) == [0.7] and S._stages(0.5) == [0.5]
    seen = []
    sweep = S._sweep
    monkeypatch.setattr(S, "_sweep", lambda m, q, *a: (seen.append(q), sweep(m, q, *a)))
    for P, T, G, fe, L in ((CREASE_POINTS, CREASE_TRIANGLES, CREASE_TAGS, CREASE_FEATURES, 2.0),
                           (POCKET_POINTS, POCKET_TRIANGLES, POCKET_TAGS, POCKET_FEATURES, 6.0)):
        worst = {}
        for q in (0.7, 0.8, 0.9):
            V, F, _ = S.improve_worst(P, T, G, min_quality=q, feature_edges=fe, max_length=L)
            worst[q] = quality.triangle_quality(V, F).min()
        assert worst[0.8] >= worst[0.7] and worst[0.9] >= worst[0.7]
    assert seen == [0.7, 0.7, 0.8, 0.7, 0.9] * 2


@settings(max_examples=60, deadline=None, derandomize=True)
@given(k=st.integers(1, 40), scale=st.integers(-6, 3), seed=st.integers(0, 2**32 - 1),
       kind=st.sampled_from(["random", "degenerate", "point", "collinear"]))
def test_sliver_cleanup_small_fans_on_python_floats_have_numpys_bits(k, scale, seed, kind):
    """Below ``SMALL`` triangles the cleanup's quality and normals run on Python floats:
    the bits of the numpy formulas (which decide every accept/refuse), degenerate
    triangles included."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    p = np.random.default_rng(seed).normal(size=(k, 3, 3)) * 10.0 ** scale
    if kind == "degenerate":
        p[:, 2] = p[:, 1]
    elif kind == "point":
        p[:] = p[:, :1]
    elif kind == "collinear":
        p[:, 2] = 2 * p[:, 1] - p[:, 0]
    fast_q, fast_n = S._quality(p), S._normal(p)
    old = S.SMALL
    try:
        S.SMALL = 0
        assert np.array_equal(fast_q, S._quality(p)) and np.array_equal(fast_n, S._normal(p))
    finally:
        S.SMALL = old


def test_sliver_cleanup_fan_rows_follow_the_triangles():
    """The cleanup's tuple copy of the triangles (its membership tests), its kept triangle
    qualities and point classes stay true through the operations: after a run, every live
    row is its triangle, every kept quality and class is the one computed afresh."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    P, T, G = POCKET_POINTS, POCKET_TRIANGLES, POCKET_TAGS
    info = topology.edge_info(T)
    fixed = np.zeros(len(P), bool)
    fixed[info.edges[info.counts != 2].ravel()] = True      # the open rim, as improve_worst fixes it
    m = S._Mesh(P, T, G, fixed, list(map(tuple, np.sort(POCKET_FEATURES, 1).tolist())))
    m.qualities()          # measured once, then kept up to date through the operations
    for _ in range(3):
        for t in np.flatnonzero(m.alive):
            if m.alive[t]:    # as improve_worst: the first operation that applies
                any(op(m, int(t), 45.0, 6.0) for op in (S._try_flip, S._try_collapse, S._try_move,
                                                         S._try_flip_relax))
    assert len(m.T) > len(T) and len(m.rows) <= len(m.T)
    # every live triangle's kept quality for the sweeps is the one measured afresh, bit for bit
    alive = m.alive
    assert np.array_equal(m.qualities()[alive], S._quality(m.P[m.T[alive]]))
    assert all(m.rows[t] == tuple(m.T[t].tolist()) for t in list(m.rows))
    # rows are made for the triangles the loop looks at only: one fan of a larger surface
    big = generate("lv-wall")
    mb = S._Mesh(big.points, big.triangles, big.tags, np.zeros(big.n_points, bool), [])
    assert len(mb.rows) == 0
    v = int(big.triangles[0, 0])
    mb.neighbours(v)
    assert set(mb.rows) == mb.tris_of(v) and all(v in mb.rows[t] for t in mb.rows)
    # the kept qualities the operations read are those of the live triangles where they are now
    live = [t for t in np.flatnonzero(m.alive) if t not in m.q_dirty]
    assert live and all(m.quality_min([t]) == S._quality(m.P[m.T[[t]]])[0] for t in live)
    # and the kept classes those of the points' fans now
    kept = dict(m.cls_cache)
    m.cls_cache.clear()
    assert kept and all(S._cls(m, v) == c for v, c in kept.items())
    for t in np.flatnonzero(m.alive):
        for v in m.T[t]:
            assert t in m.tris_of(int(v))


def test_sliver_cleanup_may_keep_an_edge_longer_than_the_limit_it_already_had():
    """A flip of a too-long edge in a flat fan: its new edge is shorter, but the kept sides
    are longer than ``max_length`` as they were before; the flip is allowed (MMG leaves a
    few edges past 2 h, and the worst triangle of a CT blood pool sat on one), while a
    move that would lengthen the longest edge past the limit is not."""
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    # a long thin rhombus split along its long diagonal: two flat needles; flipping gives
    # two better triangles whose sides (length ~2.06) are past max_length 2
    P = np.array([[0, 0, 0], [4, 0, 0], [2, 0.5, 0], [2, -0.5, 0]], float)
    T = np.array([[0, 1, 2], [1, 0, 3]])
    G = np.array([1, 1])
    from cardiomesh_cli.kernels import sliver_cleanup as S

    q0 = quality.triangle_quality(P, T).min()
    V, F, _ = improve_worst(P, T, G, min_quality=0.8, max_length=2.0)
    assert quality.triangle_quality(V, F).min() > q0 and sorted(map(sorted, F.tolist())) == [[0, 2, 3], [1, 2, 3]]
    # the rule itself: new edges past the limit only up to the longest the old triangles had
    m = S._Mesh(P, T, G, np.zeros(len(P), bool), [])
    flipped = np.array([[2, 0, 3], [3, 1, 2]])
    assert S._acceptable(m, [0, 1], flipped, 45.0, 2.0)          # sides 2.06 < the old 4
    # a sliver beside a tall triangle: the flip mends the sliver (0.12 -> 0.28) but its new
    # edge (3.05) is longer than any the two had (3.04): refused past a limit of 3, not of 4
    P2 = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.05, 0], [0.5, -3, 0]], float)
    m2 = S._Mesh(P2, T, G, np.zeros(len(P2), bool), [])
    assert quality.triangle_quality(P2, flipped).min() > 2 * quality.triangle_quality(P2, T).min()
    assert not S._acceptable(m2, [0, 1], flipped, 45.0, 3.0)
    assert S._acceptable(m2, [0, 1], flipped, 45.0, 4.0)


def test_touching_chambers_are_refused_and_each_remeshes(tmp_path, capsys):
    """The whole-heart label surface after repair: closed chambers a hair apart.  Remeshed
    together they would cross, so remesh refuses at once (exit 2, one line naming the
    touching components and what to do); each chamber on its own meets the figures."""
    from cardiomesh_cli.algorithms.remeshing import touching_components
    from cardiomesh_cli.algorithms.repair import repair_mesh
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh

    heart = repair_mesh(generate("seg-heart"))[0]
    close, parts, nearest = touching_components(heart, 0.2)
    assert parts == 5 and close > 1000 and 0 < nearest < 0.2
    src = tmp_path / "heart.vtp"
    write_mesh(heart, src)
    capsys.readouterr()
    assert main(["remesh", str(src), "--size", "2", "-o", str(tmp_path / "r.vtp")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "5 components of the surface touch" in err[0] and "extract" in err[0], err
    assert not (tmp_path / "r.vtp").exists()
    # one chamber (the left atrium, tag 2) alone: no neighbour, remeshed to the figures
    la = heart.select_cells(heart.tags == 2)
    assert touching_components(la, 0.2)[0] == 0
    h = 1.5
    out = remesh_surface(la, h)
    e = quality.edge_lengths(out.points, out.triangles)
    assert np.mean((e >= h / 2) & (e <= 2 * h)) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3


def test_the_benchmark_sweep_prints_a_row_per_case_and_size(capsys):
    """``bench_segmentation.py --sweep``: one row per case and size, the worst triangle of
    the sweep against the 0.3 target."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        import bench_segmentation
    finally:
        sys.path.pop(0)
    assert bench_segmentation.main(["--sweep", "3", "--cases", "seg-lv-cavity"]) == 0
    out = capsys.readouterr().out
    assert out.count("seg-lv-cavity") == 1 and "%" in out
    worst = float(out.split("worst triangle over the sweep")[1].split()[0])
    assert worst >= 0.3
    # an open surface stays open: valid, as `remesh` judges it (closed is asked of closed inputs)
    assert bench_segmentation.main(["--sweep", "2", "--cases", "tube-stair12"]) == 0
    assert "0 result(s) `remesh` would refuse" in capsys.readouterr().out


def test_a_curved_tag_that_loses_area_is_remeshed_again_closer(monkeypatch):
    """lv-wall on 1.5 mm voxels at size 3: MMG's chords at 0.4 h from the surface cut inside
    the small cavity, its endocardium (tag 6) lost 4.0 % against the parametric surface; the
    pass is redone on that tag alone at half the Hausdorff distance: within 2.5 %, the other
    figures kept."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing

    h = 3.0
    truth = tag_areas(samples.generate("lv-wall"))
    wall = generate("lv-wall", staircase=1.5)
    out = remesh_surface(wall, h)
    after = tag_areas(out)
    assert abs(after[6] / truth[6] - 1) < 0.025, after[6] / truth[6] - 1
    assert abs(after[7] / truth[7] - 1) < 0.015
    assert edge_share_in_range(out, h) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    monkeypatch.setattr(remeshing, "STAIRCASE_AREA_RETRY", 0.0)
    before = tag_areas(remesh_surface(wall, h))
    assert before[6] / truth[6] - 1 < -0.03          # without the retry (measured -4.0 %)


def test_sliver_cleanup_collapse_along_a_crease_keeps_the_crease():
    """A point that slides along a crease into its neighbour hands its other crease edge on:
    (gone, u) becomes (keep, u), so the crease stays a feature past the collapse (it was
    dropped: flippable, and its ends taken for fixed points)."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    # a flat strip, the crease along y = 0 with one short edge (1 -> 2) on it
    xs = [0.0, 1.0, 1.08, 2.0, 3.0]
    P = np.array([[x, 0.0, 0.0] for x in xs] + [[x, 1.0, 0.1] for x in (0.0, 1.0, 2.0, 3.0)]
                 + [[x, -1.0, 0.1] for x in (0.0, 1.0, 2.0, 3.0)])

    T = np.array([[0, 1, 5], [1, 6, 5], [1, 2, 6], [2, 3, 6], [3, 7, 6], [3, 4, 7], [4, 8, 7],
                  [0, 9, 1], [1, 9, 10], [1, 10, 2], [2, 10, 3], [3, 10, 11], [3, 11, 4], [4, 11, 12]])
    G = np.zeros(len(T), np.int32)
    crease = [(0, 1), (1, 2), (2, 3), (3, 4)]
    fixed = np.zeros(len(P), bool)
    fixed[[0, 4, 5, 8, 9, 12]] = True
    m = S._Mesh(P, T, G, fixed, crease)
    assert S._cls(m, 3) == 1
    bad = int(np.argmin(S._quality(P[T])))
    assert 2 in T[bad] and 1 in T[bad]
    assert S._try_collapse(m, bad, 45.0, np.inf)
    gone = 2 if not any(2 in m.T[t] for t in np.flatnonzero(m.alive)) else 1
    keep = 3 - gone
    assert m.key(keep, 3) in m.features and m.key(keep, 0) in m.features
    assert not any(gone in k for k in m.features)
    # both ends of the crease's new edge are still points on one crease, free to slide
    assert S._cls(m, 3) == 1 and S._cls(m, keep) == 1


def test_sliver_cleanup_worst_first_stage_is_bounded_and_raises_the_worst(monkeypatch):
    """``worst_first = (q, k)``: after the target, the k worst triangles below q only, at
    most once per sweep, and the stage ends when the worst one cannot be mended: the worst
    triangle rises (crease patch 0.801 -> 0.844 with k = 2) at a bounded cost."""
    from cardiomesh_cli.kernels import sliver_cleanup as S

    P, T, G, fe = CREASE_POINTS, CREASE_TRIANGLES, CREASE_TAGS, CREASE_FEATURES
    V0, F0, G0 = S.improve_worst(P, T, G, min_quality=0.8, feature_edges=fe, max_length=2.0)
    base = quality.triangle_quality(V0, F0).min()
    tried = []
    sweep = S._sweep

    def counting(m, q, turn, length, sweeps, limit=None):
        if limit is not None:
            flip = S._try_flip
            monkeypatch.setattr(S, "_try_flip", lambda m_, t, *a: (tried.append(t), flip(m_, t, *a))[1])
        return sweep(m, q, turn, length, sweeps, limit)

    monkeypatch.setattr(S, "_sweep", counting)
    V, F, G1 = S.improve_worst(P, T, G, min_quality=0.8, feature_edges=fe, max_length=2.0, worst_first=(0.9, 2))
    q = quality.triangle_quality(V, F)
    assert q.min() > base + 0.02
    assert 0 < len(tried) <= 4 * 2              # sweeps x k: each a first operation tried

    # the tag border and the creases stay where the target's stages left them
    def border_points(X, F, FR):
        return {tuple(p) for p in X[np.unique(_tag_border_edges(F, FR))].round(12).tolist()}
    assert border_points(V, F, G1) == border_points(V0, F0, G0)
    # remeshing asks for it with its default targets, not with one given
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing

    asked = []
    improve = S.improve_worst
    monkeypatch.setattr(S, "improve_worst", lambda *a, **kw: (asked.append(kw.get("worst_first")),
                                                                 improve(*a, **kw))[1])
    surface = samples.generate("lv-endo")
    remeshing.remesh_surface(surface, 2.0)
    remeshing.remesh_surface(surface, 2.0, min_quality=0.85)
    assert asked == [S.WORST_FIRST, None] and S.WORST_FIRST[0] > remeshing.SMOOTH_MIN_QUALITY


def _jittered_sphere(levels: int, jitter: float, seed: int):
    """A unit sphere from an octahedron split ``levels`` times, its points moved by up to
    ``jitter`` edge lengths in random directions and put back on the sphere (slivers, caps
    and needles where the jitter is large), tagged 1 / 2 by the side of a random plane."""
    P = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)
    T = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    for _ in range(levels):
        e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), 1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(P) + inv.reshape(3, -1).T          # the midpoints of edges 01, 12, 20
        P = np.vstack([P, 0.5 * (P[uniq[:, 0]] + P[uniq[:, 1]])])
        a, b, c = T.T
        m01, m12, m20 = mid.T
        T = np.concatenate([np.stack([a, m01, m20], 1), np.stack([m01, b, m12], 1),
                            np.stack([m20, m12, c], 1), np.stack([m01, m12, m20], 1)])
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    h = np.linalg.norm(P[T[:, 0]] - P[T[:, 1]], axis=1).mean()
    P = P + jitter * h * rng.uniform(-1, 1, P.shape)
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    n = rng.normal(size=3)
    tags = np.where(P[T].mean(1) @ n > 0.2, 2, 1).astype(np.int32)
    return P, T, tags


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), jitter=st.sampled_from([0.1, 0.25, 0.4]),
       target=st.sampled_from([0.3, 0.6, 0.8, 0.9]), worst_first=st.booleans(), creases=st.booleans())
def test_sliver_cleanup_invariants_on_jittered_spheres(seed, jitter, target, worst_first, creases):
    """Whatever the pass does on a closed, tagged, jittered sphere: the result is closed,
    manifold and consistently oriented with the same Euler characteristic, no triangle is
    worse than the input's worst, every point is used, tags stay the input's, and the area
    moves by less than 3 % overall and 5 % per tag (a 512-triangle unit sphere, 42 % of it
    below 0.8 at the largest jitter: collapses remove up to a third of its points, and every
    chord of the coarser polyhedron cuts inside the sphere: -1.2 % there)."""
    from cardiomesh_cli.kernels.sliver_cleanup import improve_worst

    P, T, G = _jittered_sphere(3, jitter, seed)
    fe = None
    if creases:   # a great circle of edges as a crease inside the tags
        info = topology.edge_info(T)
        mid = 0.5 * (P[info.edges[:, 0]] + P[info.edges[:, 1]])
        fe = info.edges[np.abs(mid[:, 2]) < 0.05]
    q0 = quality.triangle_quality(P, T).min()
    V, F, FR = improve_worst(P, T, G, min_quality=target, feature_edges=fe,
                             worst_first=(0.9, 8) if worst_first else None)
    info = topology.edge_info(F)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    assert len(V) - len(info.edges) + len(F) == 2                      # still a sphere
    assert np.array_equal(np.unique(F), np.arange(len(V)))
    assert quality.triangle_quality(V, F).min() >= q0 - 1e-12
    assert set(np.unique(FR)) <= set(np.unique(G))
    a0, a1 = topology.triangle_areas(P, T), topology.triangle_areas(V, F)
    assert abs(a1.sum() / a0.sum() - 1) < 0.03
    for g in np.unique(G):
        assert abs(a1[FR == g].sum() / a0[G == g].sum() - 1) < 0.05
    assert topology.signed_volume(V, F) > 0                             # still outward


def test_an_mmg_pocket_is_remeshed_again_and_a_flap_dropped(monkeypatch):
    """MMG glued a tiny closed pocket onto an edge of the 1.2 mm biv-wall at size 1.5 (two
    points 0.1 mm apart, four triangles), which the quality pass then collapsed to a flap (two
    triangles on the same points, wound opposite ways): the command refused its own result
    as non-manifold.  Now the pass is redone (with a smaller size around the pocket), and
    any flap left is dropped."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    seen = []
    real = remeshing._new_nonmanifold

    def spy(F_out, input_nonmanifold):
        out = real(F_out, input_nonmanifold)
        seen.append(len(out))
        return out

    monkeypatch.setattr(remeshing, "_new_nonmanifold", spy)
    s = samples.generate("biv-wall", staircase=1.2)
    out = remesh_surface(s, 1.5)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert seen[0] > 0 and seen[-1] == 0                   # found in the first try, gone in the retry
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.5   # measured 0.762 (the flap: 0.494)
    # a flap on a closed surface: both triangles dropped, their lone point too
    from conftest import icosphere

    P, T = icosphere(5.0, 1)
    a, b = T[0, 0], T[0, 1]
    v = len(P)
    P2 = np.vstack([P, 0.5 * (P[a] + P[b]) + 0.01])
    T2 = np.vstack([T, [[v, a, b], [a, v, b]]])
    R2 = np.ones(len(T2), np.int32)
    V3, F3, FR3 = remeshing._drop_flaps(P2, T2, R2)
    assert np.array_equal(V3, P) and np.array_equal(F3, T) and len(FR3) == len(T)
    # nothing to drop, or a pair whose removal would open the surface: unchanged
    assert remeshing._drop_flaps(P, T, np.ones(len(T), np.int32))[1] is T
    twice = np.vstack([T, T[:1, ::-1]])                     # a triangle doubled the other way
    assert len(remeshing._drop_flaps(P, twice, np.ones(len(twice), np.int32))[1]) == len(twice)


def test_a_glued_thin_blade_is_remeshed_again_finer_there_only(monkeypatch):
    """The staircased RV cavity on 1.5 mm voxels at size 1.5: MMG glued the two sheets of its
    thin crescent blade onto one edge (four triangles).  The pass was redone at half, then a
    quarter of the Hausdorff distance on the whole cavity tag, which refined every curved part
    of it: 97.4 % of the edges in [h/2, 2h].  Now it is redone with 0.7 × the size within 3
    sizes of the glued edge: the edge gone, 99.5 % (99.8 % with the short edges collapsed)."""
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    seen, hmins = [], []
    real, real_mmg = remeshing._new_nonmanifold, remeshing.mmgs_remesh

    def spy(F_out, input_nonmanifold):
        out = real(F_out, input_nonmanifold)
        seen.append(len(out))
        return out

    def mmg(*a, **k):
        hmins.append((k.get("hmin"), k.get("local_hausdorff")))
        return real_mmg(*a, **k)

    monkeypatch.setattr(remeshing, "_new_nonmanifold", spy)
    monkeypatch.setattr(remeshing, "mmgs_remesh", mmg)
    h = 1.5
    s = generate("biv-rv-endo", staircase=1.5)

    def in_range(o):
        e = topology.edge_info(o.triangles).edges
        L = np.linalg.norm(o.points[e[:, 0]] - o.points[e[:, 1]], axis=1)
        return float(np.mean((L >= 0.5 * h) & (L <= 2 * h)))

    out = remesh_surface(s, h)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert seen[0] > 0 and seen[1] == 0                    # glued in the first try, not in the second
    assert hmins[1][1] is None                             # no Hausdorff distance lowered on a tag
    assert hmins[1][0] < hmins[0][0]                       # the hmin that lets the finer size be met
    assert in_range(out) >= 0.99                           # measured 99.79 %
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.5   # measured 0.756
    a0, a1 = topology.tag_areas(s.points, s.triangles, s.tags), topology.tag_areas(out.points, out.triangles, out.tags)
    assert all(abs(a1[t] / a0[t] - 1) < 0.02 for t in a0)  # measured -1.0 % / +1.7 %
    # the way before: the whole tag at a lower Hausdorff distance
    monkeypatch.setattr(remeshing, "POCKET_SIZE_FACTOR", 0.0)
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)
    assert in_range(remesh_surface(s, h)) < 0.98           # measured 97.43 %


def test_a_quality_pass_that_crosses_is_redone_around_the_crossing(monkeypatch):
    """On biv-wall staircased at 1.5 mm voxels, size 1.0, the quality pass made the thin RV
    wall cross itself and was dropped whole, leaving MMG's worst triangle (0.000).  Now it runs
    again with the points near the crossing kept as MMG made them."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels import sliver_cleanup
    from cardiomesh_cli.validate import failures

    calls = []
    real = sliver_cleanup.improve_worst

    def spy(*a, **k):
        calls.append(k.get("fixed"))
        return real(*a, **k)

    monkeypatch.setattr(sliver_cleanup, "improve_worst", spy)
    _as_found(monkeypatch)
    out = remesh_surface(samples.generate("biv-wall", staircase=1.5), 1.0)
    assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    assert len(calls) >= 2 and calls[0] is None and calls[-1] is not None and calls[-1].any()
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3    # measured 0.392


def test_caps_of_three_feature_edges_are_flipped_from_140_degrees(monkeypatch):
    """The RV cavity staircased on 1.2 mm voxels at 1.0: caps of 148-154° whose three edges are
    all features (the rebuilt crescent tips), which the cap flip took only from 160°."""
    _assert_rule_mends(monkeypatch, "biv-rv-endo", 1.2, 1.0, {"CAP_ANGLE": 160.0}, 0.5)  # measured 0.624 / 0.263


def test_corners_a_hair_apart_merge(monkeypatch):
    """The biventricular wall staircased on 1.5 mm voxels at 2: triangles of three feature edges,
    one of them 0.09 mm between two corners (where feature curves meet), stayed needles of quality
    0.15-0.17 until a corner may merge into the point across a short feature edge."""
    _assert_rule_mends(monkeypatch, "biv-wall", 1.5, 2.0, {"CORNER_RATIO": 0.0}, 0.4)  # measured 0.448 / 0.173


def test_a_presmoothing_that_crosses_is_redone_with_the_points_there_kept(monkeypatch):
    """The RV cavity staircased on 1.3 mm voxels at 4: the pre-smoothing drew the crescent's two
    sheets through each other (2 crossing pairs before MMG, which no Hausdorff distance undid:
    ``remesh`` refused its own result, 3 pairs).  When MMG's first pass cannot undo it, all runs
    again with the input's 43 points near the crossing kept.  (The thin tips rebuilt as then: the
    rebuild's own crossing test now puts back the 5 points that made it cross, worst 0.303.)"""
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    _as_found(monkeypatch)
    s = samples.generate("biv-rv-endo", staircase=1.3)
    clean = ["closed", "manifold", "oriented", "no_self_intersections"]
    out = remesh_surface(s, 4.0)
    assert failures(out, clean) == []
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.5     # measured 0.697
    monkeypatch.setattr(remeshing, "PRESMOOTH_RETRIES", 0)
    before = remesh_surface(s, 4.0)
    assert any("self-intersecting" in f for f in failures(before, clean))


def test_rebuilt_tips_mmg_cannot_keep_apart_are_dropped(monkeypatch):
    """The RV cavity staircased on 1 mm voxels at 2: its rebuilt thin tips (a blade) come so thin
    that MMG's first pass crosses them at every Hausdorff distance (``remesh`` would refuse its
    result: 7 pairs); then all runs again without the rebuild (STAIRCASE_TIPS_FALLBACK)."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    monkeypatch.setattr(remeshing, "CREASE_MAX_BRANCHING", 0.0)   # the creases as then
    s = samples.generate("biv-rv-endo", staircase=1.0)
    clean = ["closed", "manifold", "oriented", "no_self_intersections"]
    out = remesh_surface(s, 2.0)
    assert failures(out, clean) == []
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3     # measured 0.449
    monkeypatch.setattr(remeshing, "STAIRCASE_TIPS_FALLBACK", False)
    before = remesh_surface(s, 2.0)
    assert any("self-intersecting" in f for f in failures(before, clean))


def test_the_teeth_of_a_thin_blades_end_are_not_a_crease(monkeypatch):
    """The RV cavity staircased on 1.3 mm voxels at 4: near the apex the voxels cut the
    crescent's blade short, and its end is sharp all over, a network of zig-zag steps (15-24 %
    of its points join three or more sharp edges) that was kept as ridges through the
    pre-smoothing and MMG: 6 % of the edges under h/2, worst triangle 0.30.  A curve of sharp
    edges is a crease only as a chain (``CREASE_MAX_BRANCHING``), so the teeth are smoothed."""
    from cardiomesh_cli import samples
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.algorithms.remeshing import edge_dihedrals
    from cardiomesh_cli.validate import failures

    h = 4.0
    s = samples.generate("biv-rv-endo", staircase=1.3)

    def figures(out):
        assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
        L = quality.edge_lengths(out.points, out.triangles)
        return np.mean((L >= h / 2) & (L <= 2 * h)), quality.triangle_quality(out.points, out.triangles).min()

    calls = []

    def recorded(*args):
        calls.append(args)
        return crease_edges(*args)

    monkeypatch.setattr(remeshing, "crease_edges", recorded)
    inside, worst = figures(remesh_surface(s, h))
    assert inside >= 0.99 and worst >= 0.6                   # measured 99.83 %, 0.780
    monkeypatch.undo()
    # what the rule drops, on the pre-smoothed points where the remesher first looks for
    # creases: curves inside a tag that branch; none of the kept ones does
    P, F, G, angle, min_length = calls[0][:5]
    kept = crease_edges(P, F, G, angle, min_length)
    monkeypatch.setattr(remeshing, "CREASE_MAX_BRANCHING", 0.0)
    every = crease_edges(P, F, G, angle, min_length)
    n = len(P)
    key = lambda e: np.sort(e, 1)[:, 0] * n + np.sort(e, 1)[:, 1]  # noqa: E731
    dropped = every[~np.isin(key(every), key(kept))]
    assert len(dropped) > 50 and set(key(kept)) <= set(key(every))
    deg = np.bincount(dropped.ravel(), minlength=n)
    assert (deg >= 3).sum() > 0.1 * (deg > 0).sum()
    edges, tri2, _ = edge_dihedrals(P, F)
    inner = G[tri2[:, 0]] == G[tri2[:, 1]]
    inner_kept = kept[np.isin(key(kept), key(edges[inner]))]
    deg = np.bincount(inner_kept.ravel(), minlength=n)
    assert (deg >= 3).sum() <= 0.1 * max((deg > 0).sum(), 1)
    # without the rule (and without the short edges' collapse, which mends part of it): the teeth stay
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)
    inside, worst = figures(remesh_surface(s, h))
    assert inside < 0.97 and worst < 0.45                    # measured 93.96 %, 0.303


def test_a_result_worse_without_the_sharp_networks_is_made_again_with_them(monkeypatch, capsys):
    """The RV cavity staircased on 1 mm voxels at 1.0: with its base's teeth smoothed (not
    creases) MMG left a notch in the wall beside the cap that the quality pass could not flatten
    without crossing the cap (worst 0.18); the segmentation path then runs again with the sharp
    networks kept as creases and returns the better result (``CREASE_NETWORK_FLOOR``).  (With
    the short edges collapsed before the quality pass the notch is gone before the rerun is
    needed, 0.556: the mechanism is tested without it.)"""
    from cardiomesh_cli import console, samples
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.validate import failures

    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)
    s = samples.generate("biv-rv-endo", staircase=1.0)
    clean = ["closed", "manifold", "oriented", "no_self_intersections"]
    monkeypatch.setitem(console._state, "quiet", False)
    out = remesh_surface(s, 1.0)
    err = capsys.readouterr().err
    assert "again with them kept as creases" in err, err
    assert failures(out, clean) == []
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.45     # measured 0.546
    monkeypatch.setattr(remeshing, "CREASE_NETWORK_FLOOR", 0.0)
    before = remesh_surface(s, 1.0)
    assert failures(before, clean) == []
    assert quality.triangle_quality(before.points, before.triangles).min() < 0.3  # measured 0.184


def test_rings_remesh_resamples_a_jagged_open_ring(cli, tmp_path):
    """The tube staircased on 0.8 mm voxels at size 4: its two jagged rings kept exactly (the
    default) keep their 0.8 mm edges and the triangles beside them small (1,587 triangles, a
    quarter of the edges in [h/2, 2h]), with a warning that says so; ``--rings remesh`` resamples
    them: >= 99 % of the edges in range, <= 1.5x the triangles asked, still two rings."""
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.kernels.topology import boundary_loops

    src = tmp_path / "tube.vtp"
    write_mesh(generate("tube", staircase=0.8), src)
    s = read_mesh(src)
    ring_points = np.unique(np.concatenate(boundary_loops(s.triangles)))
    r = cli("remesh", src, "--size", 4, "-o", tmp_path / "keep.vtp")
    assert r.code == 0 and "--rings remesh" in r.err
    kept = read_mesh(tmp_path / "keep.vtp")
    kept_ring = np.concatenate(boundary_loops(kept.triangles))
    assert np.allclose(np.sort(kept.points[kept_ring], axis=0), np.sort(s.points[ring_points], axis=0))
    r = cli("remesh", src, "--size", 4, "--rings", "remesh", "-o", tmp_path / "re.vtp")
    assert r.code == 0 and "--rings remesh" not in r.err
    out = read_mesh(tmp_path / "re.vtp")
    L = quality.edge_lengths(out.points, out.triangles)
    assert np.mean((L >= 2.0) & (L <= 8.0)) >= 0.99                       # measured 99.8 %
    area = topology.triangle_areas(out.points, out.triangles).sum()
    assert out.n_cells <= 1.5 * area / (np.sqrt(3) / 4 * 16)               # measured 323 (~1.0x)
    assert len(boundary_loops(out.triangles)) == 2
    assert cli("remesh", src, "--size", 4, "--rings", "cut", "-o", tmp_path / "x.vtp").code == 2
