"""Output checks proportional to what an operation can break (issue 16): thicken and
connect surfaces test only the triangle pairs their change can have made cross.

The claims, checked here on random small surfaces (hypothesis, derandomized by the
conftest profile) with the whole-surface test as the judge:

* the grouped test (``groups`` 1/2/3 per triangle) reports exactly the pairs of the
  whole test whose groups OR to 3;
* after moving some points, the triangles :func:`changed_groups` puts in group 3 hold
  every crossing the move created: whole(after) - whole(before) is inside the grouped
  test of the moved surface;
* the two-surface test (``surfaces_intersect``) is the cross part of the whole test.

And each check still fires on a case built to break it: a warp pushing a wall into
another part of the surface, a band crossing an input, two inputs crossing.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cardiomesh_cli.algorithms.surface_thickening import changed_groups, thicken_points, unfold_displacement
from cardiomesh_cli.kernels.intersect import self_intersecting_pairs, surfaces_intersect
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.validate import SurfaceFacts, failures, self_intersections

PROPERTY = settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def bumpy(draw):
    """One to three bumpy icospheres, often crossing each other, and up to two large
    triangles across them."""
    sub = draw(st.integers(1, 2))
    p, t = icosphere(1.0, sub)
    P, T = [], []
    for k in range(draw(st.integers(1, 3))):
        r = np.array(draw(st.lists(st.floats(0.7, 1.3), min_size=len(p), max_size=len(p))))
        shift = np.array([draw(st.floats(0.5, 2.5)) * k, draw(st.floats(-0.3, 0.3)), 0.0])
        T.append(t + sum(len(x) for x in P))
        P.append(p * r[:, None] + shift)
    for _ in range(draw(st.integers(0, 2))):
        # a large triangle across the spheres (its box spans many grid cells)
        v = np.array(draw(st.lists(st.floats(-1.5, 3.5), min_size=9, max_size=9))).reshape(3, 3)
        T.append(np.array([[0, 1, 2]]) + sum(len(x) for x in P))
        P.append(v)
    return np.vstack(P), np.vstack(T)


def _rows(pairs) -> set:
    return {tuple(map(int, x)) for x in np.asarray(pairs).reshape(-1, 2)}


@PROPERTY
@given(bumpy(), st.data())
def test_grouped_test_is_the_whole_test_restricted(surf, data):
    P, T = surf
    g = np.array(data.draw(st.lists(st.sampled_from([1, 2, 3]), min_size=len(T), max_size=len(T))), np.uint8)
    whole = self_intersecting_pairs(P, T)
    asked = [p for p in _rows(whole) if (g[p[0]] | g[p[1]]) == 3]
    got = self_intersecting_pairs(P, T, groups=g)
    assert _rows(got) == set(asked)
    assert np.array_equal(got, np.array(sorted(asked), np.int64).reshape(-1, 2))   # sorted, as the whole test
    # through the validation (coincident points merged, degenerate triangles left out) too
    v = self_intersections(P, T, groups=g)
    assert _rows(v) == {p for p in _rows(self_intersections(P, T)) if (g[p[0]] | g[p[1]]) == 3}


@PROPERTY
@given(bumpy(), st.data())
def test_grouped_test_of_a_few_changed_triangles_is_the_whole_test_restricted(surf, data):
    """Groups as an operation gives them (a few changed triangles in group 3 near one
    spot, or two parts 1 and 2 that meet in a corner): the test runs on the triangles
    that can meet an asked partner, on their own grid, and still finds exactly the
    asked pairs of the whole test."""
    P, T = surf
    c = P[T].mean(1)
    centre = P[data.draw(st.integers(0, len(P) - 1))]
    d = np.linalg.norm(c - centre, axis=1)
    g = np.ones(len(T), np.uint8)
    if data.draw(st.booleans()):
        g[d <= np.quantile(d, data.draw(st.floats(0.01, 0.2)))] = 3
    else:
        g[c[:, 0] > np.quantile(c[:, 0], data.draw(st.floats(0.5, 0.95)))] = 2
    whole = self_intersecting_pairs(P, T)
    asked = sorted(p for p in _rows(whole) if (g[p[0]] | g[p[1]]) == 3)
    got = self_intersecting_pairs(P, T, groups=g)
    assert np.array_equal(got, np.array(asked, np.int64).reshape(-1, 2))


@PROPERTY
@given(bumpy(), st.data())
def test_changed_triangles_hold_every_new_crossing(surf, data):
    """Random displacements of a random subset of the points (some snapped onto another
    point or onto an edge's midpoint: coincident points, degenerate triangles)."""
    P, T = surf
    n = len(P)
    rng = np.random.default_rng(data.draw(st.integers(0, 2 ** 32 - 1)))   # hypothesis draws the seed
    moving = rng.random(n) < data.draw(st.sampled_from([0.02, 0.1, 0.5]))
    scale = data.draw(st.sampled_from([0.02, 0.2, 0.8]))
    Q = P + np.where(moving[:, None], rng.uniform(-1, 1, (n, 3)) * scale, 0.0)
    for _ in range(data.draw(st.integers(0, 3))):
        i, j = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, n - 1))
        if data.draw(st.booleans()):
            Q[i] = Q[j]                                    # coincident with another point
        else:
            e = T[data.draw(st.integers(0, len(T) - 1))]
            Q[i] = 0.5 * (Q[e[0]] + Q[e[1]])               # onto an edge: degenerate triangles
        moving[i] = True
    before, after = SurfaceFacts(Surface(P, T)), SurfaceFacts(Surface(Q, T))
    g = changed_groups(before, after, moving)
    local = _rows(self_intersections(Q, T, after.vertex_groups, after.degenerate, g))
    whole_after = _rows(self_intersections(Q, T))
    whole_before = _rows(self_intersections(P, T))
    assert local == {p for p in whole_after if g[p[0]] == 3 or g[p[1]] == 3}
    assert whole_after - whole_before <= local


@PROPERTY
@given(bumpy(), bumpy())
def test_two_surface_test_is_the_cross_part_of_the_whole_test(a, b):
    (p1, t1), (p2, t2) = a, b
    p2 = p2 + np.array([1.0, 0.5, 0.0])
    P, T = np.vstack([p1, p2]), np.vstack([t1, t2 + len(p1)])
    n1 = len(t1)
    whole = {(i, j - n1) for i, j in _rows(self_intersecting_pairs(P, T)) if i < n1 <= j}
    assert _rows(surfaces_intersect(p1, t1, p2, t2)) == whole


def test_grouped_test_empty_and_trivial_cases():
    p, t = icosphere(1.0, 1)
    P, T = np.vstack([p, p + [0.5, 0, 0]]), np.vstack([t, t + len(p)])
    whole = self_intersecting_pairs(P, T)
    assert len(whole) > 0
    assert len(self_intersecting_pairs(P, T, groups=np.ones(len(T), np.uint8))) == 0   # no pair ORs to 3
    assert np.array_equal(self_intersecting_pairs(P, T, groups=np.full(len(T), 3, np.uint8)), whole)
    g = np.r_[np.ones(len(t), np.uint8), np.full(len(t), 2, np.uint8)]
    assert np.array_equal(self_intersecting_pairs(P, T, groups=g), whole)   # every crossing is across
    with pytest.raises(ValueError):
        self_intersecting_pairs(P, T, groups=np.ones(3, np.uint8))
    with pytest.raises(ValueError):
        SurfaceFacts(Surface(P, T)).limit_self_intersections(np.zeros(len(T), np.uint8))


# --------------------------------------------------------------------------- thicken

def _two_spheres(gap: float = 0.25):
    """Sphere A (thin array on its side facing B) beside sphere B."""
    p, t = icosphere(1.0, 3)
    P = np.vstack([p, p + [2.0 + gap, 0.0, 0.0]])
    T = np.vstack([t, t + len(p)])
    s = Surface(P, T, np.r_[np.ones(len(t)), np.full(len(t), 2)].astype(np.int32))
    thin = np.zeros(len(P), bool)
    thin[:len(p)] = p[:, 0] > 0.6
    s.point_data["thickness"] = np.where(thin, 0.1, 5.0)
    return s, thin


def test_thicken_into_another_part_of_the_surface_is_refused(tmp_path, cli):
    from cardiomesh_cli.io import write_mesh

    s, thin = _two_spheres()
    # the warp (0.45 along the normals of A's facing cap) pushes A into B: crossings
    # between moved and unmoved triangles, which no smoothing of directions undoes
    res = thicken_points(s.points, s.triangles, s.point_data["thickness"], 1.0)
    assert len(self_intersections(res.points, s.triangles)) > 0          # the failure this guards against
    src = tmp_path / "two.vtp"
    write_mesh(s, src)
    out = tmp_path / "o.vtp"
    r = cli("thicken", src, "--min", "1.0", "-o", out)
    assert r.code == 2 and "self-intersecting" in r.err and not out.exists()
    # a small warp that stays clear of B is written, checked by the local test
    r = cli("thicken", src, "--min", "0.2", "-o", out)
    assert r.code == 0, r.err


def test_thicken_crossing_reported_by_the_local_check_and_unfolded():
    """A warp folding a wall onto itself (one point shot through the sphere's far side):
    the local test sees it, the guard smooths it or reports it unresolved."""
    p, t = icosphere(1.0, 3)
    w = np.zeros_like(p)
    i = int(np.argmax(p[:, 0]))
    w[i] = [-2.5, 0.0, 0.0]                                 # through the sphere and out of its far side
    free = np.zeros(len(p), bool)
    free[i] = True
    g = changed_groups(SurfaceFacts(Surface(p, t)), SurfaceFacts(Surface(p + w, t)), free)
    assert len(self_intersections(p + w, t, groups=g)) > 0
    assert _rows(self_intersections(p + w, t, groups=g)) == _rows(self_intersections(p + w, t))
    _, _, resolved, tested = unfold_displacement(p, t, w, free)
    # one free point among fixed ones cannot be unfolded by smoothing: reported, and the
    # tested surface's (limited) facts still hold the crossing
    assert not resolved
    assert failures(tested, ["no_self_intersections"])


def test_thicken_output_facts_are_limited_and_match_the_whole_test():
    from cardiomesh_cli.algorithms.surface_thickening import thicken_surface

    s, _ = _two_spheres(0.6)
    out, res = thicken_surface(s, "thickness", 0.4)
    assert res.passes == 1 and res.moved.any()
    f = SurfaceFacts.of(out)
    assert f.si_groups is not None and (f.si_groups == 3).sum() < out.n_cells
    assert failures(out, ["no_self_intersections"]) == []
    assert len(self_intersections(out.points, out.triangles)) == 0
    # the limit is the output object's: a copy (a file read back, a pipeline's kept
    # mesh) or the same surface changed in place is tested whole
    assert SurfaceFacts.of(out.copy()).si_groups is None
    out.points[0] += 1e-3
    assert SurfaceFacts.of(out).si_groups is None


# ------------------------------------------------------------------- connect surfaces

def _tube(n_around=24, n_along=6, z0=0.0, z1=1.0, r=1.0):
    a = 2 * np.pi * np.arange(n_around) / n_around
    z = np.linspace(z0, z1, n_along)
    P = np.stack([np.tile(r * np.cos(a), n_along), np.tile(r * np.sin(a), n_along), np.repeat(z, n_around)], 1)
    i, j = np.meshgrid(np.arange(n_along - 1), np.arange(n_around), indexing="ij")
    a0 = (i * n_around + j).ravel()
    b0 = (i * n_around + (j + 1) % n_around).ravel()
    T = np.concatenate([np.stack([a0, b0, b0 + n_around], 1), np.stack([a0, b0 + n_around, a0 + n_around], 1)])
    return Surface(P, T)


def _with_plate(s: Surface, z: float, half: float = 3.0, x0: float = 0.0) -> Surface:
    plate = np.array([[x0 - half, -half, z], [x0 + half, -half, z], [x0 + half, half, z], [x0 - half, half, z]])
    return Surface(np.vstack([s.points, plate]), np.vstack([s.triangles, np.array([[0, 1, 2], [0, 2, 3]]) + s.n_points]))


def test_connect_inputs_crossing_each_other_are_refused(tmp_path, cli):
    """Surface 1 carries a plate cutting through surface 2 far from the band: the two
    inputs cross, which the limited result check still tests (surface 1 vs surface 2)."""
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces
    from cardiomesh_cli.io import write_mesh

    lower = _with_plate(_tube(24, 5, 0, 1, 1.0), 2.6)     # the plate at z = 2.6 cuts the upper tube
    upper = _tube(24, 5, 1.6, 3, 1.0)
    out, _, _ = connect_surfaces(lower, upper, "near:0,0,1", "near:0,0,1.6")
    assert SurfaceFacts.of(out).si_groups is not None
    assert any("self-intersecting" in f for f in failures(out, ["no_self_intersections"]))
    f1, f2, o = tmp_path / "a.vtp", tmp_path / "b.vtp", tmp_path / "o.vtp"
    write_mesh(lower, f1)
    write_mesh(upper, f2)
    r = cli("connect", "surfaces", f1, f2, "-o", o, "--ring1", "near:0,0,1", "--ring2", "near:0,0,1.6")
    assert r.code == 2 and "self-intersecting" in r.err and not o.exists()


def test_connect_band_crossing_an_input_is_refused():
    """A plate of surface 1 lying across the gap: the band cuts it."""
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces

    lower = _with_plate(_tube(24, 5, 0, 1, 1.0), 1.3)
    upper = _tube(24, 5, 1.6, 3, 1.0)
    out, _, _ = connect_surfaces(lower, upper, "near:0,0,1", "near:0,0,1.6")
    si = SurfaceFacts.of(out).self_intersections
    assert len(si) > 0
    band = np.flatnonzero(SurfaceFacts.of(out).si_groups == 3)
    assert np.isin(si, band).any(1).all()                   # every reported pair has a band triangle
    assert _rows(si) == _rows(self_intersections(out.points, out.triangles))


def test_connect_crossing_inside_one_input_is_that_inputs():
    """A crossing inside surface 1, far from the band, is the input's: the result check of
    the connection does not report it (``cardiomesh check`` of the result does)."""
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces

    lower = _with_plate(_tube(24, 5, 0, 1, 1.0), 0.5, half=0.5, x0=1.0)   # a plate through the tube wall
    upper = _tube(24, 5, 1.6, 3, 1.0)
    out, _, _ = connect_surfaces(lower, upper, "near:0,0,1", "near:0,0,1.6")
    assert failures(out, ["no_self_intersections"]) == []
    assert len(self_intersections(out.points, out.triangles)) > 0          # the whole test sees it


def test_connect_trimmed_triangles_are_new():
    from cardiomesh_cli.algorithms.surface_connection import new_triangles

    s = _tube(24, 5, 0, 1, 1.0)
    assert not new_triangles(s, s).any()
    cut = Surface(s.points.copy(), s.triangles.copy())
    cut.points[3] += [0.0, 0.0, 0.01]                       # a moved point: its triangles are new
    new = new_triangles(s, cut)
    assert np.array_equal(np.flatnonzero(new), np.flatnonzero((s.triangles == 3).any(1)))


@PROPERTY
@given(bumpy())
def test_grid_finds_every_overlapping_pair(surf):
    """The broad phase (including the large triangles' plane-filtered cells and their
    repeats) keeps every crossing pair: its candidates are pairs of triangles not
    sharing a vertex whose boxes overlap (found by brute force), the ones it leaves out
    do not cross, and the whole test is the exact test of all the overlapping pairs."""
    from cardiomesh_cli.kernels import intersect as K

    P, T = surf
    i, j = np.triu_indices(len(T), 1)
    ok = np.ones(len(i), bool)
    for p in range(3):
        for q in range(3):
            ok &= T[i, p] != T[j, q]
    lo, hi = K._boxes(P, T)
    for ax in range(3):
        ok &= (lo[i, ax] <= hi[j, ax]) & (lo[j, ax] <= hi[i, ax])
    brute = np.stack([i[ok], j[ok]], 1)
    E = K._grid_entries(lo, hi, K._cell_size(P, T), lo.min(0), None, T, P)
    cand = _rows(K._cell_pairs(E, T))
    assert cand <= _rows(brute)
    left = np.array(sorted(_rows(brute) - cand), np.int64).reshape(-1, 2)
    assert len(K.intersecting_pairs(P, T, left)) == 0
    assert _rows(self_intersecting_pairs(P, T)) == _rows(K.intersecting_pairs(P, T, brute))
