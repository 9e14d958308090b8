"""kernels.ring_area: a planar cap's ring, reduced to chords by a remesher, encloses the area of
the ring it was given again; nothing else moves."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.kernels.ring_area import restore_ring_areas
from cardiomesh_cli.kernels.topology import tag_areas as _tag_areas

CAP, WALL, TOP = 10, 1, 2


def cup(radius, n: int, height: float = 8.0, z_of=None):
    """A closed cup: a cap (tag 10, a fan from its centre) on the ring radius(θ) at z = z_of(θ)
    (0), a wall (tag 1) straight up from the ring, a top (tag 2); n ring points."""
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = radius(th) if callable(radius) else np.full(n, float(radius))
    z = z_of(th) if z_of is not None else np.zeros(n)
    ring = np.c_[r * np.cos(th), r * np.sin(th), z]
    top = np.c_[ring[:, :2], z + height]
    P = np.vstack([ring, top, [[0.0, 0.0, z.mean()], [0.0, 0.0, z.mean() + height]]])
    i = np.arange(n)
    j = (i + 1) % n
    c0, c1 = 2 * n, 2 * n + 1
    cap = np.c_[np.full(n, c0), j, i]                       # facing -z (outward)
    wall = np.vstack([np.c_[i, j, n + j], np.c_[i, n + j, n + i]])
    lid = np.c_[np.full(n, c1), n + i, n + j]
    T = np.vstack([cap, wall, lid])
    tags = np.r_[np.full(n, CAP), np.full(2 * n, WALL), np.full(n, TOP)]
    return P, T, tags


def tag_areas(P, T, tags):
    return _tag_areas(P, T, tags)


def test_chords_of_a_circle_enclose_its_area_again():
    """A 240-point circular ring remeshed to 60 points (every 4th: chords, -0.18 % of the cap):
    the ring's points move out by the chords' sagitta, the cap's area is the input's again (and
    the top's, the other planar cap); the wall, at right angles to the planes, owns no ring."""
    V0, F0, G0 = cup(10.0, 240)
    V, F, G = cup(10.0, 60)
    a0, a1 = tag_areas(V0, F0, G0), tag_areas(V, F, G)
    assert a1[CAP] / a0[CAP] - 1 < -0.0015
    V2, report = restore_ring_areas(V0, F0, G0, V, F, G)
    assert sorted(r[0] for r in report) == [TOP, CAP]
    a2 = tag_areas(V2, F, G)
    assert abs(a2[CAP] / a0[CAP] - 1) < 2e-4 and abs(a2[TOP] / a0[TOP] - 1) < 2e-4
    moved = np.flatnonzero(np.linalg.norm(V2 - V, axis=1) > 0)
    assert set(moved.tolist()) == set(range(120))           # the rings' points, not the centres
    r = np.linalg.norm(V2[:60, :2], axis=1)
    assert np.all(r > 10.0) and np.all(r < 10.0 + 0.15 * 2 * np.pi * 10 / 60)
    assert np.allclose(V2[:60, 2], 0.0)                      # in the ring's plane


def test_a_wiggly_ring_cut_across_by_chords():
    """A jagged ring (r = 10 + 0.4 sin 12θ, 480 points) given 48 points: the chords cut across
    the wiggles' crests (-0.36 % of the cap); after, within 0.03 % (measured 0.016 %)."""
    radius = lambda th: 10.0 + 0.4 * np.sin(12 * th)            # noqa: E731
    V0, F0, G0 = cup(radius, 480)
    V, F, G = cup(radius, 48)
    a0 = tag_areas(V0, F0, G0)[CAP]
    before = tag_areas(V, F, G)[CAP] / a0 - 1
    V2, report = restore_ring_areas(V0, F0, G0, V, F, G)
    after = tag_areas(V2, F, G)[CAP] / a0 - 1
    assert before < -0.003 and abs(after) < 3e-4 and report


def test_fixed_points_and_non_planar_rings_stay():
    V0, F0, G0 = cup(10.0, 240)
    V, F, G = cup(10.0, 60)
    fixed = np.zeros(len(V), bool)
    fixed[:10] = True
    V2, _ = restore_ring_areas(V0, F0, G0, V, F, G, fixed=fixed)
    assert np.array_equal(V2[:10], V[:10]) and not np.array_equal(V2[10:60], V[10:60])
    # a saddle-shaped ring (z = 2 sin 2θ) lies in no plane: nothing moves
    saddle = lambda th: 2.0 * np.sin(2 * th)                     # noqa: E731
    V0, F0, G0 = cup(10.0, 240, z_of=saddle)
    V, F, G = cup(10.0, 60, z_of=saddle)
    V2, report = restore_ring_areas(V0, F0, G0, V, F, G)
    assert report == [] and np.array_equal(V2, V)


def test_the_borders_of_a_band_and_a_hole():
    """A planar annulus (tag 5, radii 5 and 10, walls down from both rings): the chords of both
    rings lie inside their circles, so the band loses area at its outer ring and gains it at its
    inner one (a hole: its loop goes the other way round); both rings move out by their chords'
    sagitta, and the band has the input's area again."""
    def band(n):
        th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        i, j = np.arange(n), (np.arange(n) + 1) % n
        pts = [np.c_[r * np.cos(th), r * np.sin(th), np.full(n, z)] for r, z in ((10, 0), (5, 0), (10, -6), (5, -6))]
        P = np.vstack(pts)
        o, h, od, hd = 0, n, 2 * n, 3 * n
        ann = np.vstack([np.c_[o + i, o + j, h + j], np.c_[o + i, h + j, h + i]])   # facing +z
        outer = np.vstack([np.c_[o + j, o + i, od + i], np.c_[o + j, od + i, od + j]])
        inner = np.vstack([np.c_[h + i, h + j, hd + j], np.c_[h + i, hd + j, hd + i]])
        T = np.vstack([ann, outer, inner])
        G = np.r_[np.full(2 * n, 5), np.full(2 * n, 7), np.full(2 * n, 6)]
        return P, T, G
    V0, F0, G0 = band(240)
    V, F, G = band(48)
    a0 = tag_areas(V0, F0, G0)[5]
    V2, report = restore_ring_areas(V0, F0, G0, V, F, G)
    assert sorted(r[1] for r in report) == [48, 48]
    assert abs(tag_areas(V2, F, G)[5] / a0 - 1) < 5e-4
    r = np.linalg.norm(V2[:, :2], axis=1)
    assert np.all((r[:48] > 10.0) & (r[:48] < 10.03)) and np.all((r[48:96] > 5.0) & (r[48:96] < 5.015))


@settings(max_examples=15, deadline=None, derandomize=True)
@given(k=st.integers(2, 6), amp=st.floats(0.0, 0.4), waves=st.integers(3, 25), rx=st.floats(6.0, 14.0),
       ry=st.floats(6.0, 14.0))
def test_property_ring_area_restored_and_cap_stays_planar(k, amp, waves, rx, ry):
    """Elliptic, jagged rings of 360 points resampled at 360 // k: the cap's area after is within
    0.5 % of the input's and closer to it than before (or as close), every point stays in the
    ring's plane, and no point moves more than 0.15 of its shorter ring edge."""
    def radius(th):
        base = rx * ry / np.sqrt((ry * np.cos(th)) ** 2 + (rx * np.sin(th)) ** 2)
        return base + amp * np.sin(waves * th)
    V0, F0, G0 = cup(radius, 360)
    V, F, G = cup(radius, 360 // k)
    a0 = tag_areas(V0, F0, G0)[CAP]
    before = abs(tag_areas(V, F, G)[CAP] / a0 - 1)
    V2, _ = restore_ring_areas(V0, F0, G0, V, F, G)
    after = abs(tag_areas(V2, F, G)[CAP] / a0 - 1)
    assert after <= max(before, 1e-9) + 1e-9 and after < 0.005
    assert np.allclose(V2[:, 2], V[:, 2])
    n = len(V) // 2 - 1
    ring = V[:n]
    L = np.linalg.norm(np.roll(ring, -1, 0) - ring, axis=1)
    limit = 0.15 * np.minimum(L, np.roll(L, 1)) + 1e-12
    assert np.all(np.linalg.norm(V2[:n] - ring, axis=1) <= limit)


@pytest.mark.parametrize("case", ["seg-lv-cavity", "cone"])
def test_remesh_keeps_the_caps_area(case, monkeypatch):
    """seg-lv-cavity (ear-clipped planar caps) and its cone-capped variant at size 1.5: the caps'
    areas within 0.5 % / 2 % of the input (measured +0.03 / -0.07 %; mitral +0.02 %, aortic
    -1.75 %: the rest is the cone's, see test_fan_caps), and without the rule the planar caps lose
    their chords (-0.34 / -0.30 %)."""
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.samples import generate

    s = generate("seg-lv-cavity", **({"cone_caps": 3.0} if case == "cone" else {}))
    a0 = tag_areas(s.points, s.triangles, s.tags)
    out = remeshing.remesh_surface(s, 1.5)
    a1 = tag_areas(out.points, out.triangles, out.tags)
    tol = 0.005 if case == "seg-lv-cavity" else 0.02
    assert abs(a1[10] / a0[10] - 1) < tol and abs(a1[11] / a0[11] - 1) < tol
    if case == "seg-lv-cavity":
        monkeypatch.setattr(remeshing, "STAIRCASE_RING_AREA", False)
        off = remeshing.remesh_surface(s, 1.5)
        a2 = tag_areas(off.points, off.triangles, off.tags)
        assert a2[10] / a0[10] - 1 < -0.002 and a2[11] / a0[11] - 1 < -0.002


def test_keep_quality_holds_back_the_points_that_would_spoil_a_triangle():
    """With ``keep_quality`` no triangle ends below min(its quality before, keep_quality): with
    1.0 none gets worse at all (and the points that would spoil one stay where they were), with
    0 every point moves."""
    from cardiomesh_cli.kernels.quality import triangle_quality

    radius = lambda th: 10.0 + 0.4 * np.sin(12 * th)            # noqa: E731
    V0, F0, G0 = cup(radius, 480)
    V, F, G = cup(radius, 48)
    q0 = triangle_quality(V, F)
    free, _ = restore_ring_areas(V0, F0, G0, V, F, G, keep_quality=0.0)
    held, _ = restore_ring_areas(V0, F0, G0, V, F, G, keep_quality=1.0)
    assert np.all(triangle_quality(held, F) >= q0 - 1e-12)
    moved_free = np.linalg.norm(free - V, axis=1) > 0
    moved_held = np.linalg.norm(held - V, axis=1) > 0
    assert moved_free.sum() == 96 and moved_held.sum() < 96
    assert np.array_equal(held[moved_held], free[moved_held])   # the others' moves as without it
    assert (triangle_quality(free, F) < q0 - 1e-12).any()       # (some point would spoil one)
