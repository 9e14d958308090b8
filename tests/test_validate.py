"""Validation and repair invariants on small synthetic surfaces (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.kernels.intersect import self_intersecting_pairs, surfaces_intersect
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.validate import DEFAULT_CHECK, failures
from conftest import icosphere




def _repair(mesh, **kw):
    """The repair algorithm: (repaired mesh, list of changes)."""
    from cardiomesh_cli.algorithms.repair import repair_mesh

    fixed, report = repair_mesh(mesh, **kw)
    return fixed, report.changes


def rotation(seed):
    q = np.random.default_rng(seed).normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    return np.array([[a*a+b*b-c*c-d*d, 2*(b*c-a*d), 2*(b*d+a*c)],
                     [2*(b*c+a*d), a*a-b*b+c*c-d*d, 2*(c*d-a*b)],
                     [2*(b*d-a*c), 2*(c*d+a*b), a*a-b*b-c*c+d*d]])


def test_sphere_passes_every_default_check():
    p, f = icosphere(10, 2)
    s = Surface(p, f, np.ones(len(f), np.int32))
    assert failures(s, list(DEFAULT_CHECK) + ["closed", "tags"]) == []
    assert topology.signed_volume(p, f) > 0.95 * 4 / 3 * np.pi * 1000


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.1, 100), shift=st.floats(-1e3, 1e3))
def test_rigid_motion_keeps_validity(seed, scale, shift):
    p, f = icosphere(1, 2)
    q = p @ rotation(seed).T * scale + shift
    assert failures(Surface(q, f), DEFAULT_CHECK) == []


@settings(max_examples=25, deadline=None)
@given(mask=st.lists(st.booleans(), min_size=320, max_size=320), seed=st.integers(0, 999))
def test_repair_orients_any_flipped_subset_outward(mask, seed):
    p, f = icosphere(5, 2)
    f = f.copy()
    m = np.array(mask)
    f[m] = f[m][:, ::-1]
    fixed, changes = _repair(Surface(p, f, np.arange(len(f)) % 4))
    assert failures(fixed, ["oriented", "outward", "closed", "manifold"]) == []
    assert fixed.n_cells == len(f)
    # tags travel with their triangles
    key = lambda t: tuple(sorted(t))
    orig = {key(t): g for t, g in zip(f, np.arange(len(f)) % 4)}
    assert all(orig[key(t)] == g for t, g in zip(fixed.triangles, fixed.tags))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 999))
def test_repair_welds_a_triangle_soup(seed):
    p, f = icosphere(5, 1)
    soup_p = p[f].reshape(-1, 3)
    soup_f = np.arange(len(soup_p)).reshape(-1, 3)
    perm = np.random.default_rng(seed).permutation(len(soup_p))
    inv = np.argsort(perm)
    s = Surface(soup_p[perm], inv[soup_f])
    assert failures(s, ["closed"])
    fixed, _ = _repair(s)
    assert fixed.n_points == len(p)
    assert failures(fixed, list(DEFAULT_CHECK) + ["closed"]) == []


def test_self_intersection_found_between_overlapping_spheres():
    p1, f1 = icosphere(5, 2)
    p2, f2 = icosphere(5, 2, center=(6, 0, 0))
    both = Surface(np.vstack([p1, p2]), np.vstack([f1, f2 + len(p1)]))
    pairs = self_intersecting_pairs(both.points, both.triangles)
    assert len(pairs) > 0
    assert ((pairs[:, 0] < len(f1)) & (pairs[:, 1] >= len(f1))).all()
    assert len(surfaces_intersect(p1, f1, p2, f2)) == len(pairs)
    far = Surface(np.vstack([p1, p2 + 20]), np.vstack([f1, f2 + len(p1)]))
    assert len(self_intersecting_pairs(far.points, far.triangles)) == 0
    assert any("self-intersecting" in m for m in failures(both, ["no_self_intersections"]))


def test_boundary_loops_follow_orientation():
    p, f = icosphere(5, 2)
    keep = p[f].mean(1)[:, 2] < 2.0  # cut a cap off
    s = Surface(p, f).select_cells(keep)
    loops = topology.boundary_loops(s.triangles)
    assert len(loops) == 1
    ring = s.points[loops[0]]
    # the surface (below the hole) lies to the left walking with the outward normal up:
    # for a hole at the top of an outward sphere the ring runs clockwise seen from +z
    area_z = 0.5 * np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1])
    assert area_z < 0


def test_tet_boundary_and_inverted_detection():
    from cardiomesh_cli.mesh import VolumeMesh

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    tets = np.array([[0, 1, 2, 3], [1, 3, 2, 4]])
    m = VolumeMesh(pts, tets, "tetra", np.array([1, 1]))
    vol = topology.tet_volumes(pts, tets)
    assert vol[0] > 0 and vol[1] < 0
    assert any("inverted" in x for x in failures(m, ["no_inverted"]))
    fixed, changes = _repair(m)
    assert (topology.tet_volumes(fixed.points, fixed.cells) > 0).all() and changes
    faces, over = topology.tet_boundary_faces(fixed.cells)
    assert len(faces) == 6 and len(over) == 0


def test_outward_is_nesting_aware():
    """A wall with a cavity: the inner component faces the cavity (negative volume)."""
    p1, f1 = icosphere(12, 2)
    p2, f2 = icosphere(10, 2)
    shell = Surface(np.vstack([p1, p2]), np.vstack([f1, f2[:, ::-1] + len(p1)]))
    assert failures(shell, ["outward", "closed"]) == []
    wrong = Surface(shell.points, np.vstack([f1, f2 + len(p1)]))
    assert any("inward" in m for m in failures(wrong, ["outward"]))
    fixed, changes = _repair(wrong)
    assert failures(fixed, ["outward"]) == [] and changes
    inner = fixed.triangles[len(f1):]
    assert topology.signed_volume(fixed.points, inner) < 0 < topology.signed_volume(fixed.points, fixed.triangles[:len(f1)])
    # side-by-side closed components are each outward
    p3, f3 = icosphere(5, 2, center=(40, 0, 0))
    two = Surface(np.vstack([p1, p3]), np.vstack([f1, f3 + len(p1)]))
    assert failures(two, ["outward"]) == []


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(5, 120), st.floats(0.05, 3.0))
def test_grid_broad_phase_finds_every_overlapping_pair_once(seed, n, spread):
    """The grid broad phase = brute force over all pairs: boxes overlap, no shared vertex
    (each pair kept in one cell only: the one holding its overlap box's lower corner)."""
    from cardiomesh_cli.kernels.intersect import _cell_size, _grid_candidates

    rng = np.random.default_rng(seed)
    P = rng.random((3 * n, 3)) * np.array([10.0, 10.0, 2.0])
    P[1::3] = P[0::3] + rng.normal(scale=spread, size=(n, 3))
    P[2::3] = P[0::3] + rng.normal(scale=spread, size=(n, 3))
    T = np.arange(3 * n).reshape(n, 3)
    T[1::4, 0] = T[0::4, 0][: len(T[1::4])]  # some triangles share a vertex
    tp = P[T]
    lo, hi = tp.min(1), tp.max(1)
    got = _grid_candidates(lo, hi, _cell_size(P, T), lo.min(0), T)
    i, j = np.triu_indices(n, 1)
    ok = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    ok &= ~(T[i][:, :, None] == T[j][:, None, :]).any((1, 2))
    want = np.stack([i[ok], j[ok]], 1)
    assert np.array_equal(got, want)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([1, 7, 64, 1 << 14]))
def test_winding_numbers_match_libigl(seed, chunk):
    """The chunked 1-D winding-number kernel equals libigl's exact winding number on a
    closed sphere (0 or 1) and on an open cap (fractional), whatever the chunk size."""
    import igl

    p, f = icosphere(3.0, 2)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-5, 5, (6, 3))
    cap = f[p[f].mean(1)[:, 2] > 0.5]
    for tris in (f, cap):
        ours = topology.winding_numbers(p, tris, q, chunk=chunk)
        ref = igl.winding_number(p, np.ascontiguousarray(tris), q)
        assert np.abs(ours - ref).max() < 1e-10
    inside = np.linalg.norm(q, axis=1) < 2.5
    assert np.all(np.abs(topology.winding_numbers(p, f, q)[inside] - 1) < 1e-9)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6))
def test_vertex_components_match_scipy(seed, parts):
    """Numpy hooking + pointer jumping gives scipy's components, numbered alike, on
    several spheres with randomly permuted vertex ids and some isolated vertices."""
    rng = np.random.default_rng(seed)
    p, f = icosphere(1.0, 1)
    tris = np.vstack([f + k * len(p) for k in range(parts)])
    n = parts * len(p) + 5                                 # 5 unreferenced vertices
    perm = rng.permutation(n)
    tris = perm[tris]
    nc, lab = topology.vertex_components(n, tris)
    nc2, lab2 = topology._scipy_components(n, np.concatenate([tris[:, 0], tris[:, 1]]),
                                           np.concatenate([tris[:, 1], tris[:, 2]]))
    assert nc == nc2 == parts + 5
    assert np.array_equal(lab, lab2)
    monkey = topology.COMPONENT_MAX_ROUNDS
    try:
        topology.COMPONENT_MAX_ROUNDS = 0                  # scipy finishes the job
        assert np.array_equal(topology.vertex_components(n, tris)[1], lab2)
    finally:
        topology.COMPONENT_MAX_ROUNDS = monkey


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(1e-12, 1.0))
def test_plane_separation_prefilter_keeps_every_hit(seed, gap):
    """The plane-separation early reject never drops a pair the exact segment–triangle
    test reports, on random triangle soups and on pairs touching across a small gap
    (one triangle shifted off the other's plane by gap × its size, either way)."""
    from cardiomesh_cli.kernels.intersect import _pairs_intersect, _plane_data, _plane_separated, intersecting_pairs

    rng = np.random.default_rng(seed)
    soup = rng.uniform(0, 1, (40, 3, 3))
    base = rng.uniform(0, 1, (20, 3, 3))
    nrm = np.cross(base[:, 1] - base[:, 0], base[:, 2] - base[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    # a triangle through the plane of `base`, its vertices at heights ±gap (touching or crossing)
    side = rng.choice([-1.0, 1.0], (20, 3)) * gap
    side[:, 0] = np.abs(side[:, 0])
    other = base.mean(1)[:, None, :] + rng.normal(0, 0.5, (20, 3, 3)) + side[:, :, None] * nrm[:, None, :]
    tris3 = np.concatenate([soup, base, other])
    P = tris3.reshape(-1, 3)
    T = np.arange(len(P)).reshape(-1, 3)
    i, j = np.triu_indices(len(T), 1)
    cand = np.stack([i, j], 1)
    exact = cand[_pairs_intersect(P, T, i, j)]
    assert np.array_equal(intersecting_pairs(P, T, cand), exact)
    sep = _plane_separated(P, T, i, j, *_plane_data(P, T))
    assert not (sep & _pairs_intersect(P, T, i, j)).any()


def test_self_intersection_split_over_workers_equals_serial(monkeypatch):
    """The test split over forked workers (slabs of cells along x) reports the same
    sorted pairs as in one process, also when a worker has more crossings than it may
    report (its slab is then tested again in the parent)."""
    from cardiomesh_cli.kernels import intersect

    p, f = icosphere(1.0, 3)
    q = p + [0.9, 0.2, 0.1]
    P = np.vstack([p, q])
    T = np.vstack([f, f + len(p)])
    serial = self_intersecting_pairs(P, T)
    assert len(serial) > 20
    monkeypatch.setattr(intersect, "SI_PARALLEL_MIN", 0)
    for workers, share_pairs in (("2", 100_000), ("3", 100_000), ("2", 1)):
        monkeypatch.setenv("CARDIOMESH_THREADS", workers)
        monkeypatch.setattr(intersect, "SI_SHARE_PAIRS", share_pairs)
        lo, hi = intersect._boxes(P, T)
        assert len(intersect._x_slabs(lo, hi, intersect._cell_size(P, T), lo.min(0), int(workers))) == int(workers)
        assert np.array_equal(self_intersecting_pairs(P, T), serial)
        from cardiomesh_cli.kernels import parallel

        assert parallel.LAST_FAILED_SHARES == 0          # the forked workers ran


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 2**40), min_size=0, max_size=300), st.booleans())
def test_sort_with_order_is_a_stable_argsort(values, negative):
    """The packed value sort gives the stable argsort (and falls back to it for
    negative keys or keys too large to pack)."""
    key = np.array(values, np.int64)
    if negative and len(key):
        key[0] = -5
    big = np.array(values + [2**62], np.int64)
    for k in (key, big, key.astype(np.int32) if key.size and key.max() < 2**31 else key):
        ks, order = topology.sort_with_order(k)
        ref = np.argsort(k, kind="stable")
        assert np.array_equal(order, ref) and np.array_equal(ks, k[ref])


def test_vertex_normals_match_libigl_and_ignore_degenerate_triangles():
    """Angle- and area-weighted vertex normals equal libigl's on a sample wall; a
    collapsed triangle adds nothing and an unreferenced vertex gets 0."""
    import igl

    from cardiomesh_cli.io import read_mesh

    from conftest import DATA

    s = read_mesh(DATA / "biv_wall.vtp")
    P, T = np.ascontiguousarray(s.points), np.ascontiguousarray(s.triangles)
    for ours, kind in (("angle", igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE),
                       ("area", igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)):
        ref = np.asarray(igl.per_vertex_normals(P, T, kind))
        assert np.abs(topology.vertex_normals(P, T, ours) - ref).max() < 1e-12
    P2 = np.vstack([P, P[:1], [1e3, 1e3, 1e3]])
    T2 = np.vstack([T, [[0, len(P), T[0, 1]]]])               # collapsed: vertex 0 twice
    n2 = topology.vertex_normals(P2, T2, "angle")
    assert np.all(np.isfinite(n2)) and np.array_equal(n2[-1], np.zeros(3))
    assert np.abs(n2[1:len(P)] - topology.vertex_normals(P, T, "angle")[1:]).max() < 1e-12


def test_duplicate_cells_and_edge_lengths_packed_keys_match_row_unique():
    """The packed-key fast paths (1-D sorts) give exactly what np.unique(axis=0) gives:
    the same duplicate ids (first occurrence kept) and the same unique edge lengths."""
    import numpy as np

    from cardiomesh_cli.kernels.quality import edge_lengths
    from cardiomesh_cli.validate import duplicate_cells

    rng = np.random.default_rng(3)
    for k in (3, 4):
        for n_ids in (6, 40, 5000):
            c = rng.integers(0, n_ids, (3000, k))
            src = rng.integers(0, 3000, 80)
            c[rng.integers(0, 3000, 80)] = c[src][:, rng.permutation(k)]  # repeats, permuted
            key = np.sort(c, axis=1)
            _, first = np.unique(key, axis=0, return_index=True)
            want = np.setdiff1d(np.arange(len(c)), first)
            assert np.array_equal(duplicate_cells(c), want)
            pts = rng.random((n_ids, 3))
            pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
            e = np.unique(np.sort(np.concatenate([c[:, [i, j]] for i, j in pairs]), axis=1), axis=0)
            assert np.array_equal(edge_lengths(pts, c), np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1))


def test_volume_checks_share_one_face_sort_and_see_changed_cells():
    """tet_face_groups is cached on the mesh, and recomputed when its cells change."""
    import numpy as np

    from cardiomesh_cli.mesh import VolumeMesh
    from cardiomesh_cli.validate import tet_face_counts, volume_failures
    from cardiomesh_cli.kernels.cells import tet_face_groups

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    m = VolumeMesh(pts, np.array([[0, 1, 2, 3], [1, 2, 3, 4]]), "tetra")
    g = tet_face_groups(m)
    assert tet_face_groups(m) is g
    assert tet_face_counts(m) == (6, 0)
    m.cells = np.array([[0, 1, 2, 3], [1, 2, 3, 4], [1, 2, 3, 0]])  # a third tet on face 1-2-3 (and a duplicate)
    assert tet_face_counts(m) == (3, 1)  # the duplicate hides tet 0's faces
    probs = volume_failures(m, ["no_duplicate_cells", "conforming"])
    assert any("1 duplicate volume cells (ids 2)" in p for p in probs)
    assert any("non-conforming: 1 faces" in p for p in probs)


def test_duplicate_cells_fast_path_agrees_with_the_exact_path(monkeypatch):
    """The one-sort test (``_may_have_duplicates``) only sends meshes with repeats (or
    a hash collision) to the exact path: forcing the exact path changes no answer."""
    from cardiomesh_cli import validate
    from cardiomesh_cli.kernels import cells

    monkeypatch.setattr(cells, "KEY_CHUNK", 13)  # the keys are built by blocks: cross their edges
    rng = np.random.default_rng(7)
    for k in (3, 4):
        c = np.stack([rng.permutation(5000)[:k] for _ in range(700)])
        assert not validate._may_have_duplicates(c)
        c2 = np.concatenate([c, c[[3, 50, 3]][:, ::-1], c[[99]][:, rng.permutation(k)]])
        assert validate._may_have_duplicates(c2)
        fast = [validate.duplicate_cells(x) for x in (c, c2)]
        monkeypatch.setattr(validate, "_may_have_duplicates", lambda cells: True)
        assert all(np.array_equal(f, validate.duplicate_cells(x)) for f, x in zip(fast, (c, c2)))
        monkeypatch.undo()
        monkeypatch.setattr(cells, "KEY_CHUNK", 13)
        assert fast[0].size == 0 and list(fast[1]) == [700, 701, 702, 703]


def test_surface_facts_group_coincident_vertices_once(monkeypatch):
    """The coincident-vertex check and the self-intersection test share one grouping
    of the points (it costs a sort of all the points)."""
    from cardiomesh_cli import validate

    p, f = icosphere(10, 2)
    calls = []
    real = validate.coincident_vertex_groups
    monkeypatch.setattr(validate, "coincident_vertex_groups", lambda pts, *a: (calls.append(len(pts)), real(pts, *a))[1])
    s = Surface(p, f)
    assert failures(s, DEFAULT_CHECK) == []
    assert calls == [len(p)]
