"""The shortcuts of thicken's checks (issue 16) against the computations they replace,
on random small surfaces (hypothesis, derandomized by the conftest profile):

* ``topology.is_watertight`` (one sort) = "every edge in two triangles, once each way"
  from the edge table, and the checks give the same messages with or without it;
* the ray count of :class:`topology.RayFrame` = the solid-angle winding number,
  whenever it decides, and ``nesting_depths`` is the same both ways;
* ``vertex_normals(at=...)`` = the whole computation's bits at those points;
* ``coincident_vertex_groups`` answered by the value sort = the offset loop.
"""

from __future__ import annotations

import numpy as np
from conftest import assert_near_changed_is_boxes_asked, icosphere, watertight_by_edges
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.validate import SurfaceFacts, coincident_vertex_groups, surface_failures

PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q


@st.composite
def spheres(draw, structured: bool = False):
    """Two to four closed spheres: nested, side by side or overlapping, outward or
    inward, rotated (or axis-aligned and on the axes: a structured mesh's vertices lie in
    the planes a ray could follow)."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    k = draw(st.integers(2, 4))
    P, T = [], []
    off = 0
    for _ in range(k):
        p, t = icosphere(float(rng.uniform(0.5, 3.0)), int(rng.integers(1, 3)))
        if not structured:
            p = p @ _rotation(rng).T
            p = p * (1 + 0.15 * rng.normal(size=(len(p), 1)).clip(-2, 2))
        c = rng.integers(-2, 3, 3).astype(float) if structured else rng.uniform(-2.5, 2.5, 3)
        if rng.random() < 0.4:
            t = t[:, ::-1]
        P.append(p + c)
        T.append(t + off)
        off += len(p)
    return np.vstack(P), np.vstack(T).astype(np.int64), rng


@PROPERTY
@given(spheres(), st.sampled_from(["none", "flip", "drop", "dup", "repeat", "glue", "permute"]))
def test_watertight_is_the_edge_table_rule(case, damage):
    P, T, rng = case
    T = T.copy()
    i = int(rng.integers(len(T)))
    if damage == "flip":
        T[i] = T[i, ::-1]
    elif damage == "drop":
        T = np.delete(T, [i, (i + 7) % len(T)], axis=0)
    elif damage == "dup":
        T = np.vstack([T, T[i:i + 2]])
    elif damage == "repeat":
        T[i, 1] = T[i, 0]
    elif damage == "glue":   # two spheres sharing a vertex id (non-manifold vertex, manifold edges)
        T[T == T[-1, 0]] = T[0, 0]
    elif damage == "permute":
        perm = rng.permutation(len(P))
        T = perm[T]
    assert topology.is_watertight(T) == watertight_by_edges(T)
    # the same rule where the packed key would overflow int64 (ids said to run to 2**33):
    # the three columns sorted instead
    a = T.astype(np.int64)
    assert topology.halfedges_pair_up(a, np.roll(a, -1, axis=1), 2 ** 33) == watertight_by_edges(T)
    s = Surface(P[: T.max() + 1] if damage != "permute" else P, T)
    reqs = ["manifold", "closed", "oriented", "outward", "no_self_intersections"]
    fast = SurfaceFacts(s)
    slow = SurfaceFacts(s)
    _ = slow.edges          # the edge table known: the watertight fact comes from it
    for r in ([x] for x in reqs):
        assert surface_failures(s, r, fast) == surface_failures(s, r, slow)
    assert surface_failures(s, reqs, SurfaceFacts(s)) == surface_failures(s, reqs, slow)


@PROPERTY
@given(st.one_of(spheres(), spheres(structured=True)))
def test_ray_count_is_the_winding_number(case):
    P, T, rng = case
    # queries: random points, the spheres' own vertices and points on the axes
    Q = np.vstack([rng.uniform(-5, 5, (20, 3)), P[rng.integers(0, len(P), 10)],
                   np.c_[rng.integers(-3, 4, (6, 2)), np.zeros(6)][:, rng.permutation(3)]])
    allp = np.vstack([P, Q])
    n, lab = topology.triangle_components(len(allp), T)
    frame = topology.RayFrame(allp)
    undecided = 0
    for c in range(n):
        tc = T[lab == c]
        spans = frame.spans(tc)
        w = topology.winding_numbers(allp, tc, Q)
        for k in range(len(Q)):
            got = frame.winding(tc, spans, len(P) + k)
            if got is None:
                undecided += 1
                continue
            if np.abs(w[k] - np.round(w[k])) < 1e-6:      # off the surface: an integer
                assert got == int(np.round(w[k])), (c, k, got, w[k])
    assert undecided <= 0.2 * n * len(Q)


@PROPERTY
@given(st.one_of(spheres(), spheres(structured=True)))
def test_nesting_by_rays_is_nesting_by_solid_angles(case):
    P, T, _ = case
    n, lab = topology.triangle_components(len(P), T)
    closed = np.ones(n, bool)
    a = topology.nesting_depths(P, T, lab, n, closed)
    b = topology.nesting_depths(P, T, lab, n, closed, watertight=True)
    assert np.array_equal(a, b)


def test_nesting_falls_back_on_an_undecided_ray(monkeypatch):
    """A query the ray cannot decide is answered by the solid angles."""
    p1, f1 = icosphere(3.0, 2)
    p2, f2 = icosphere(1.0, 2)
    P = np.vstack([p1, p2])
    T = np.vstack([f1, f2[:, ::-1] + len(p1)])
    n, lab = topology.triangle_components(len(P), T)
    monkeypatch.setattr(topology.RayFrame, "winding", lambda self, *a: None)
    assert list(topology.nesting_depths(P, T, lab, n, np.ones(n, bool), watertight=True)) == [0, 1]


@PROPERTY
@given(spheres(), st.floats(0.0, 1.0))
def test_vertex_normals_at_points_are_the_same_bits(case, frac):
    P, T, rng = case
    at = rng.random(len(P)) < frac
    for weighting in ("area", "angle"):
        whole = topology.vertex_normals(P, T, weighting)
        part = topology.vertex_normals(P, T, weighting, at=at)
        assert np.array_equal(part[at], whole[at])
        assert not part[~at].any()


@PROPERTY
@given(spheres(), st.integers(0, 3))
def test_coincident_groups_value_sort(case, dupes):
    """The value-sort answer (no close projections: every point alone) and the offset
    loop agree, with and without coincident points."""
    P, _, rng = case
    P = P.copy()
    for _ in range(dupes):
        i, j = rng.integers(0, len(P), 2)
        P[j] = P[i] + 1e-13
    lab = coincident_vertex_groups(P)
    # brute force: pairs within the tolerance
    diag = np.linalg.norm(P.max(0) - P.min(0))
    d = np.linalg.norm(P[:, None] - P[None], axis=2)
    close = (d <= 1e-9 * diag) & ~np.eye(len(P), dtype=bool)
    if not close.any():
        assert np.array_equal(lab, np.arange(len(P)))
    else:
        i, j = np.nonzero(close)
        assert (lab[i] == lab[j]).all() and len(np.unique(lab)) < len(P)


@PROPERTY
@given(st.integers(0, 2**31 - 1), st.integers(5, 150), st.sampled_from([0.0, 0.25, 1.0]), st.booleans())
def test_quantized_broad_phase_is_the_exact_one(seed, n, snap, grouped):
    """The grid's pair filter by quantized boxes and packed vertex ids gives the pairs
    of the exact box and shared-vertex tests, touching boxes included (coordinates
    snapped to a lattice make many boxes meet exactly)."""
    from cardiomesh_cli.kernels import intersect as K

    rng = np.random.default_rng(seed)
    P = rng.random((3 * n, 3)) * np.array([6.0, 6.0, 2.0])
    P[1::3] = P[0::3] + rng.normal(scale=0.6, size=(n, 3))
    P[2::3] = P[0::3] + rng.normal(scale=0.6, size=(n, 3))
    if snap:
        P = np.round(P / snap) * snap
    T = np.arange(3 * n).reshape(n, 3)
    T[1::4, 0] = T[0::4, 0][: len(T[1::4])]
    groups = rng.choice(np.array([1, 3], np.uint8), n) if grouped else None
    lo, hi = K._boxes(P, T)
    E = K._grid_entries(lo, hi, K._cell_size(P, T), K._column_min(lo), groups, T, P)
    assert E["qbox"] is not None and E["vpack"] is not None
    exact = dict(E, qbox=None, vpack=None)
    assert np.array_equal(K._cell_pairs(E, T), K._cell_pairs(exact, T))


@PROPERTY
@given(st.integers(0, 2**31 - 1), st.integers(5, 120), st.integers(0, 6), st.booleans(), st.booleans())
def test_quantized_broad_phase_with_long_triangles(seed, n, n_long, grouped, big_ids):
    """Long triangles (boxes over many cells: their quantized boxes from the general
    enumeration), groups, and vertex ids too large to pack (the entries' own id columns):
    the quantized filter keeps the pairs of the exact tests, and the whole query finds the
    crossings of a brute-force test of every pair."""
    from cardiomesh_cli.kernels import intersect as K

    rng = np.random.default_rng(seed)
    P = rng.random((3 * n, 3)) * np.array([5.0, 5.0, 2.0])
    P[1::3] = P[0::3] + rng.normal(scale=0.5, size=(n, 3))
    P[2::3] = P[0::3] + rng.normal(scale=0.5, size=(n, 3))
    for k in range(min(n_long, n)):                       # stretch some across the box
        P[3 * k + 1] = P[3 * k] + rng.normal(scale=4.0, size=3)
    T = np.arange(3 * n).reshape(n, 3)
    T[1::4, 0] = T[0::4, 0][: len(T[1::4])]
    if big_ids:                                            # unused points below: ids >= 2**21
        P = np.vstack([np.zeros((1 << 21, 3)), P])
        T = T + (1 << 21)
    groups = rng.choice(np.array([1, 3], np.uint8), n) if grouped else None
    lo, hi = K._boxes(P, T)
    cell = K._cell_size(P, T)
    E = K._grid_entries(lo, hi, cell, K._column_min(lo), groups, T, P)
    assert E["qbox"] is not None and (E["vpack"] is None) == big_ids
    exact = dict(E, qbox=None, vpack=None)
    cand = K._cell_pairs(E, T)
    assert np.array_equal(cand, K._cell_pairs(exact, T))
    i, j = np.triu_indices(n, 1)
    if groups is not None:
        asked = (groups[i] | groups[j]) == 3
        i, j = i[asked], j[asked]
    brute = K.intersecting_pairs(P, T, np.stack([i, j], 1)[~(T[i][:, :, None] == T[j][:, None, :]).any((1, 2))])
    assert np.array_equal(K.self_intersecting_pairs(P, T, groups=groups), brute)


def test_box_quanta_keep_every_overlap_in_a_cell():
    """Two boxes that overlap (touching included) overlap quantized in every cell both
    are entered in, ends exactly on cell walls and a rounding apart included."""
    from cardiomesh_cli.kernels import intersect as K

    rng = np.random.default_rng(7)
    cell, origin = 0.37, np.array([-1.3, 0.2, 5.0])
    m = 4000
    a = origin + rng.integers(0, 6, (m, 3)) * cell           # on cell walls
    a += rng.choice([0.0, 1e-13, -1e-13, 0.5 * cell], (m, 3)) * rng.random((m, 1))
    b = a + rng.choice([0.0, cell, 0.3 * cell, 1e-12], (m, 3)) * rng.random((m, 3))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    lo = np.maximum(lo, origin)
    hi = np.maximum(hi, lo)
    P = np.vstack([lo, hi, np.stack([lo[:, 0], hi[:, 1], lo[:, 2]], 1)])    # triangles with these boxes
    T = np.arange(3 * m).reshape(3, m).T
    assert np.array_equal(K._boxes(P, T)[0], lo) and np.array_equal(K._boxes(P, T)[1], hi)
    E = K._grid_entries(lo, hi, cell, origin, None, T)
    assert E["qbox"] is not None and E["vpack"] is not None
    got = K._cell_pairs(E, T)
    want = K._cell_pairs(dict(E, qbox=None, vpack=None), T)
    assert len(want) > 100 and np.array_equal(got, want)


def test_packed_vertex_test_finds_every_shared_id():
    from cardiomesh_cli.kernels import intersect as K

    rng = np.random.default_rng(1)
    a = rng.integers(0, 6, (5000, 3))
    b = rng.integers(0, 6, (5000, 3))
    a[:, 0] = (1 << 21) - 1 - a[:, 0]      # ids at the top of the field too
    want = (a[:, :, None] == b[:, None, :]).any((1, 2))
    pa = K._packed_ids([a[:, k] for k in range(3)])
    pb = K._packed_ids([b[:, k] for k in range(3)])
    assert np.array_equal(K._share_vertex(pa, pb), want)
    assert K._packed_ids([np.array([1 << 21]), np.array([0]), np.array([0])]) is None


@PROPERTY
@given(spheres(), st.floats(0.0, 0.6), st.booleans())
def test_near_changed_is_boxes_asked(case, frac, unused):
    """The kept triangles that can meet a changed one, by vertex flags = by their boxes;
    the grid origin from the used points = from the boxes."""
    from cardiomesh_cli.kernels import intersect as K

    P, T, rng = case
    if unused:   # points no triangle uses, beyond the others
        P = np.vstack([P, rng.uniform(-20, 20, (5, 3))])
    groups = np.where(rng.random(len(T)) < frac, 3, 1).astype(np.uint8)
    groups[int(rng.integers(len(T)))] = 3
    assert_near_changed_is_boxes_asked(P, T, groups)
    assert np.array_equal(K._grid_origin(P, T), K._column_min(K._boxes(P, T)[0]))


@PROPERTY
@given(spheres(), st.floats(0.0, 1.0))
def test_moved_surface_areas_from_the_input(case, frac):
    """The facts of a moved surface, its areas seeded from the input's where nothing
    moved: the same areas, degenerate triangles and change groups as computed afresh."""
    from cardiomesh_cli.algorithms.surface_thickening import changed_groups

    P, T, rng = case
    before = SurfaceFacts(Surface(P, T))
    _ = before.degenerate
    moving = rng.random(len(P)) < frac
    Q = P + np.where(moving[:, None], rng.normal(scale=0.05, size=P.shape), 0.0)
    if rng.random() < 0.3:
        Q[np.flatnonzero(moving)[:1]] = Q[T[0, 0]]      # a moved point onto another
    after = SurfaceFacts(Surface(Q, T))
    g = changed_groups(before, after, moving)
    fresh = SurfaceFacts(Surface(Q, T))
    assert np.array_equal(after.triangle_areas, fresh.triangle_areas)
    assert np.array_equal(after.degenerate, fresh.degenerate)
    assert np.array_equal(g, changed_groups(SurfaceFacts(Surface(P, T)), fresh, moving))


def test_slab_split_finds_the_serial_pairs(monkeypatch):
    """The split over cores by slabs of grid cells along x (each worker its own grid):
    the crossing pairs of the one-process test, grouped or not, with long triangles met
    in cells of several slabs, and with a worker's share over its report size."""
    from cardiomesh_cli.kernels import intersect as K
    from cardiomesh_cli.kernels import parallel

    rng = np.random.default_rng(3)
    n = 3000
    P = rng.random((3 * n, 3)) * np.array([8.0, 3.0, 3.0])
    P[1::3] = P[0::3] + rng.normal(scale=0.25, size=(n, 3))
    P[2::3] = P[0::3] + rng.normal(scale=0.25, size=(n, 3))
    for k in range(12):                                    # long triangles across slabs
        P[3 * k + 1] = P[3 * k] + np.array([6.0, 0.5, 0.3]) * rng.normal(size=3)
    T = np.arange(3 * n).reshape(n, 3)
    groups = rng.choice(np.array([1, 3], np.uint8), n, p=[0.6, 0.4])
    serial = {g is None: K.self_intersecting_pairs(P, T, groups=g) for g in (None, groups)}
    assert len(serial[True]) > 100 and 0 < len(serial[False]) < len(serial[True])
    lo, hi = K._boxes(P, T)
    slabs = K._x_slabs(lo, hi, K._cell_size(P, T), K._column_min(lo), 3)
    assert len(slabs) == 3 and slabs[0][1] < -(1 << 40) and slabs[-1][2] > 1 << 40
    assert all(a[2] == b[1] for a, b in zip(slabs, slabs[1:]))
    monkeypatch.setattr(K, "SI_PARALLEL_MIN", 0)
    for workers, share_pairs in (("2", 100_000), ("3", 100_000), ("4", 5)):
        monkeypatch.setenv("CARDIOMESH_THREADS", workers)
        monkeypatch.setattr(K, "SI_SHARE_PAIRS", share_pairs)
        for g in (None, groups):
            assert np.array_equal(K.self_intersecting_pairs(P, T, groups=g), serial[g is None])
            assert parallel.LAST_FAILED_SHARES == 0


def test_plane_data_and_pair_test_are_the_fancy_indexed_ones():
    """The narrow phase's corners by ``np.take``: the same bits as ``P[T]`` and
    ``topology.triangle_normals`` (degenerate triangles included), the same hits."""
    from cardiomesh_cli.kernels import intersect as K

    rng = np.random.default_rng(5)
    P = rng.normal(size=(600, 3)) * 1e3
    T = rng.integers(0, 600, (2000, 3))
    T[:20, 1] = T[:20, 0]
    tp = P[T]
    want_long = np.sqrt(np.max([np.einsum("ij,ij->i", d, d) for d in (tp[:, 1] - tp[:, 0], tp[:, 2] - tp[:, 1],
                                                                       tp[:, 0] - tp[:, 2])], axis=0))
    n, longest = K._plane_data(P, T)
    assert n.tobytes() == topology.triangle_normals(P, T).tobytes() and longest.tobytes() == want_long.tobytes()
    assert not n[:20].any()
    ta, tb = rng.integers(0, 2000, 50_000), rng.integers(0, 2000, 50_000)
    want = np.zeros(len(ta), bool)
    for X, Y in ((ta, tb), (tb, ta)):
        for i, j in ((0, 1), (1, 2), (2, 0)):
            want |= K._segments_hit_triangles(P[T[X, i]], P[T[X, j]], P[T[Y, 0]], P[T[Y, 1]], P[T[Y, 2]])
    assert want.sum() > 100 and np.array_equal(K._pairs_intersect(P, T, ta, tb), want)
