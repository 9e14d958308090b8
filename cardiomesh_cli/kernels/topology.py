"""Vectorised surface topology: edges, boundary, manifoldness, orientation,
connected components, boundary loops, signed volume."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class EdgeInfo:
    edges: np.ndarray          # (E, 2) sorted vertex pairs
    counts: np.ndarray         # (E,) how many triangles use each edge
    inconsistent: np.ndarray   # (E,) bool: used twice in the same direction
    _halfedge_edge: np.ndarray | None = None   # (3m,) see halfedge_edge
    #: (order of the half-edges sorted by edge, their edges' starts): halfedge_edge, built
    #: when first asked for (the checks and the rings of a surface need none: at 1M
    #: triangles its running count and scatter were 0.03 s of each edge table)
    _sorted: tuple | None = None

    @property
    def halfedge_edge(self) -> np.ndarray:
        """(3m,) edge id of each half-edge (tri i: rows 3i..3i+2)."""
        if self._halfedge_edge is None:
            order, starts = self._sorted
            first = np.zeros(len(order), np.int64)
            first[starts[1:]] = 1
            inv = np.empty(len(order), np.int64)
            inv[order] = np.cumsum(first)
            self._halfedge_edge = inv
        return self._halfedge_edge

    def boundary_halfedge_ids(self) -> np.ndarray:
        """Ids (ascending) of the half-edges on an edge of one triangle:
        ``flatnonzero(counts[halfedge_edge] == 1)``, without ``halfedge_edge`` when it was
        not built."""
        if self._halfedge_edge is not None or self._sorted is None:
            return np.flatnonzero(self.counts[self.halfedge_edge] == 1)
        order, starts = self._sorted
        return np.sort(order[starts[self.counts == 1]])

    @property
    def boundary(self) -> np.ndarray:
        return self.edges[self.counts == 1]

    @property
    def nonmanifold(self) -> np.ndarray:
        return self.edges[self.counts > 2]


def column_min(a: np.ndarray) -> np.ndarray:
    """``a.min(0)`` of an (m, 3) array by columns (a reduction over the rows of a narrow
    array is ~30x slower than over contiguous columns; the same values)."""
    return np.array([a[:, k].min() for k in range(a.shape[1])], a.dtype)


def column_max(a: np.ndarray) -> np.ndarray:
    """``a.max(0)``, as :func:`column_min`."""
    return np.array([a[:, k].max() for k in range(a.shape[1])], a.dtype)


def sort_with_order(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sorted keys, order)`` of a 1-D integer array, stable (equal keys keep their
    order).  Non-negative keys with (max + 1) × length < 2**62 (edge, face and cell
    keys of meshes up to ~1e7 vertices) are sorted as values with the index packed
    below them: one ``np.sort`` of int64, 3–10× faster than a stable ``argsort``."""
    key = np.asarray(key).ravel()
    E = len(key)
    if E and key.dtype.kind in "iu" and key.min() >= 0 and (float(key.max()) + 1.0) * E < 2.0 ** 62:
        return np.divmod(np.sort(key.astype(np.int64) * E + np.arange(E)), E)
    order = np.argsort(key, kind="stable")
    return key[order], order


def unique_sorted(x: np.ndarray, return_inverse: bool = False, return_counts: bool = False):
    """``np.unique`` of an integer array (flattened) by one sort: numpy 2.4's unique, when
    asked for the values only, inserts every element into a hash table (3M vertex ids,
    500k distinct: 1.29 s instead of 0.036 s; 1M tags 25 ms instead of 3 ms).  Other
    dtypes (floats, with their NaN rule) go to ``np.unique``."""
    x = np.asarray(x).ravel()
    if x.dtype.kind not in "iub":
        return np.unique(x, return_inverse=return_inverse, return_counts=return_counts)
    if x.size == 0:
        out = [x.copy()]
        if return_inverse:
            out.append(np.zeros(0, np.int64))
        if return_counts:
            out.append(np.zeros(0, np.int64))
        return out[0] if len(out) == 1 else tuple(out)
    if not (return_inverse or return_counts):
        xs = np.sort(x)
        return xs[np.r_[True, xs[1:] != xs[:-1]]]
    xs, order = sort_with_order(x)
    first = np.r_[True, xs[1:] != xs[:-1]]
    out = [xs[first]]
    if return_inverse:
        inv = np.empty(x.size, np.int64)
        inv[order] = np.cumsum(first) - 1
        out.append(inv)
    if return_counts:
        idx = np.flatnonzero(first)
        out.append(np.diff(np.r_[idx, x.size]))
    return tuple(out)


def halfedges(tris: np.ndarray) -> np.ndarray:
    """(3m, 2) directed half-edges: (v0,v1), (v1,v2), (v2,v0) of each triangle."""
    return tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def edge_keys(tris: np.ndarray, n: int | None = None) -> tuple[np.ndarray, int]:
    """``(key, n)``: per half-edge of :func:`halfedges` (same order) the undirected
    edge key min·n + max, n = largest vertex id + 1 unless given (no (3m, 2)
    half-edge table: the triangles against their rolled copy, in place)."""
    a = np.asarray(tris).astype(np.int64, copy=False)
    if n is None:
        n = int(a.max()) + 1 if a.size else 1
    b = np.roll(a, -1, axis=1)   # half-edge k of a triangle: (v_k, v_k+1), as halfedges()
    key = np.minimum(a, b).ravel()
    key *= n
    key += np.maximum(a, b).ravel()
    return key, n


def edge_info(tris: np.ndarray) -> EdgeInfo:
    """The undirected edges of ``tris`` (sorted vertex pairs, in key order), how many
    triangles use each, which are used twice in the same direction, and the edge of every
    half-edge of :func:`halfedges`.  One sort of packed (key, index) integers and few
    temporaries: the fresh memory of a command's first edge table cost more than its
    arithmetic (0.24 s of a 1M-triangle command, warm 0.095 s; now 0.08 s)."""
    tris = np.asarray(tris)
    m = len(tris)
    if m == 0:
        z = np.zeros((0, 2), np.int64)
        return EdgeInfo(z, np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0, np.int64))
    a = tris.astype(np.int64, copy=False)
    n = int(a.max()) + 1
    E = 3 * m
    nb, ib = max(1, (n - 1).bit_length()), max(1, (E - 1).bit_length())
    if 2 * nb + 1 + ib <= 62 and a.min() >= 0:
        return _edge_info_packed(a, nb, ib)
    return _edge_info_divmod(a, n)


def _edge_info_packed(a: np.ndarray, nb: int, ib: int) -> EdgeInfo:
    """:func:`edge_info` by one sort of (smaller id, larger id, direction, half-edge)
    packed in bit fields (ids below 2**nb, half-edges below 2**ib): shifts and masks
    instead of divisions, and the direction read from the sorted keys (an edge of two
    half-edges is consistent when their direction bits differ) instead of a gather and
    a running count: ~25% cheaper.  Within an edge the half-edges come in direction
    order, not index order: nothing returned depends on that order."""
    E = a.size
    b = np.roll(a, -1, axis=1)  # half-edge k of a triangle: (v_k, v_k+1)
    key = np.minimum(a, b).ravel()
    key <<= nb
    key |= np.maximum(a, b).ravel()
    key <<= 1
    key |= (a > b).ravel()
    del b
    key <<= ib
    key |= np.arange(E, dtype=np.int64)
    key.sort()
    order = key & ((1 << ib) - 1)
    key >>= ib
    direction = key & 1
    key >>= 1                     # the undirected edge: smaller id << nb | larger id
    first, starts, uniq, counts = _runs(key)
    del key, first
    # an edge shared by two triangles is consistent iff they traverse it in opposite directions
    two = np.flatnonzero(counts == 2)
    inconsistent = np.zeros(len(starts), bool)
    inconsistent[two] = direction[starts[two]] == direction[starts[two] + 1]
    edges = np.stack([uniq >> nb, uniq & ((1 << nb) - 1)], 1)
    return EdgeInfo(edges, counts, inconsistent, _sorted=(order, starts))


def _runs(xs: np.ndarray):
    """(first of each run, run starts, run values, run lengths) of the sorted ``xs``."""
    first = np.empty(len(xs), bool)
    first[0] = True
    np.not_equal(xs[1:], xs[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return first, starts, xs[starts], np.diff(np.append(starts, len(xs)))


def _edge_info_divmod(a: np.ndarray, n: int) -> EdgeInfo:
    """:func:`edge_info` with keys min·n + max (any ids; the index packed below the key
    when it fits, else a stable argsort)."""
    E = a.size
    b = np.roll(a, -1, axis=1)  # half-edge k of a triangle: (v_k, v_k+1)
    forward = (a < b).ravel()
    key = np.minimum(a, b).ravel()
    key *= n
    key += np.maximum(a, b).ravel()
    del b
    if a.min() >= 0 and (float(n) * n + 1.0) * E < 2.0 ** 62:
        key *= E  # the index packed below the key: one sort, stable
        key += np.arange(E, dtype=np.int64)
        key.sort()
        xs, order = np.divmod(key, E)
    else:
        order = np.argsort(key, kind="stable")
        xs = key[order]
    del key
    first, starts, uniq, counts = _runs(xs)
    del xs
    inv = np.empty(E, np.int64)
    inv[order] = np.cumsum(first) - 1
    # forward half-edges per edge: differences of a running count at the runs' ends
    fs = np.cumsum(forward[order], dtype=np.int64)
    fsum = np.diff(np.concatenate([[0], fs[np.append(starts[1:], E) - 1]]))
    # an edge shared by two triangles is consistent iff they traverse it in opposite directions
    inconsistent = (counts == 2) & (fsum != 1)
    edges = np.stack(np.divmod(uniq, n), 1)
    return EdgeInfo(edges, counts, inconsistent, inv)


def is_watertight(tris: np.ndarray) -> bool:
    """Whether every edge of ``tris`` is used by exactly two triangles, once in each
    direction (closed, manifold and consistently oriented: ``edge_info`` has every count
    2 and no inconsistent edge), from one sort of a key per half-edge, with no order,
    no inverse, no counts: the undirected edge and, in the lowest bit, the direction.
    Sorted, those keys must come in pairs (2e, 2e + 1), one per edge.  A repeated vertex
    (half-edge (a, a), always direction 0) never pairs."""
    a = np.asarray(tris)
    m = len(a)
    if m == 0 or m % 2:
        return False   # 3m half-edges in pairs: m even
    a = a.astype(np.int64, copy=False)
    n = int(a.max()) + 1
    if a.min() < 0:
        info = edge_info(a)
        return bool((info.counts == 2).all() and not info.inconsistent.any())
    return halfedges_pair_up(a, np.roll(a, -1, axis=1), n)   # half-edge k of a triangle: (v_k, v_k+1)


def halfedges_pair_up(a: np.ndarray, b: np.ndarray, n: int) -> bool:
    """Whether the directed half-edges (a[i], b[i]) (int64 arrays of one shape, ids in
    [0, n)) come in pairs: every undirected edge exactly twice, once each way (the rule
    of :func:`is_watertight`).  One sort of a key per half-edge: the undirected edge and,
    in the lowest bit, the direction; sorted, the keys must come as (2e, 2e + 1).  A
    repeated vertex (half-edge (v, v), direction 0) never pairs."""
    if a.size % 2:
        return False
    if 2.0 * n * n + 2.0 >= 2.0 ** 63:    # the key would overflow: sort the three columns
        lo, hi = np.minimum(a, b).reshape(-1), np.maximum(a, b).reshape(-1)
        d = (a > b).reshape(-1)
        o = np.lexsort((d, hi, lo))
        lo, hi, d = lo[o], hi[o], d[o]
        return bool(np.array_equal(lo[0::2], lo[1::2]) and np.array_equal(hi[0::2], hi[1::2])
                    and not d[0::2].any() and d[1::2].all())
    key = np.minimum(a, b)
    key *= n
    hi = np.maximum(a, b)
    key += hi
    key <<= 1
    np.greater(a, b, out=hi)              # the direction bit
    key += hi
    del hi
    key = key.reshape(-1)
    key.sort()
    even, odd = key[0::2], key[1::2]
    if (even & 1).any():
        return False
    even += 1
    return bool(np.array_equal(odd, even))


def boundary_halfedges(tris: np.ndarray, info: EdgeInfo | None = None) -> np.ndarray:
    """Directed half-edges on the boundary, oriented as in their triangle."""
    info = info or edge_info(tris)
    # the boundary ones only (not the (3m, 2) table of all half-edges): same rows, same order
    h = info.boundary_halfedge_ids()
    t = np.asarray(tris, np.int64).reshape(-1)
    i, k = np.divmod(h, 3)
    return np.stack([t[h], t[3 * i + (k + 1) % 3]], 1)


def boundary_loops(tris: np.ndarray, info: EdgeInfo | None = None) -> list[np.ndarray]:
    """Ordered boundary loops (vertex ids), each following the triangles' orientation.

    The loops come out in a deterministic order (by smallest vertex id); callers that
    select a ring must use labels or positions (``cardiomesh_cli.rings``), never this order.
    """
    bhe = boundary_halfedges(tris, info)
    if len(bhe) == 0:
        return []
    # next vertex along the boundary; pinched vertices (two outgoing) are resolved in order
    order = np.lexsort((bhe[:, 1], bhe[:, 0]))
    bhe = bhe[order]
    starts = {}
    for a, b in bhe:  # loop over boundary edges only
        starts.setdefault(int(a), []).append(int(b))
    used = set()
    loops = []
    for a0 in sorted(starts):
        while starts.get(a0):
            loop = [a0]
            a = a0
            while True:
                nxts = starts.get(a)
                if not nxts:
                    break
                b = nxts.pop(0)
                used.add((a, b))
                if b == a0:
                    break
                loop.append(b)
                a = b
                if len(loop) > len(bhe) + 1:
                    break
            loops.append(np.array(loop, np.int64))
    return loops


#: hooking rounds of :func:`vertex_components` before it hands the graph to scipy
#: (meshes need 2–7: measured on 100k–1M triangles, with ids in mesh or random order)
COMPONENT_MAX_ROUNDS = 64


def vertex_components(n_points: int, tris: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the vertices (through triangles): ``(count, label per
    vertex)``, components numbered in the order of their smallest vertex
    (:func:`graph_components` on two edges per triangle)."""
    tris = np.asarray(tris, np.int64).reshape(-1, 3)
    if len(tris) == 0:
        return n_points, np.arange(n_points)
    # two edges per triangle connect its three vertices
    return graph_components(n_points, np.concatenate([tris[:, 0], tris[:, 1]]),
                            np.concatenate([tris[:, 1], tris[:, 2]]))


def graph_components(n: int, i: np.ndarray, j: np.ndarray) -> tuple[int, np.ndarray]:
    """``(count, label per node)`` of the undirected graph on ``n`` nodes with edges
    (i, j), the components numbered in the order of their smallest node.

    Numpy only (importing ``scipy.sparse.csgraph`` costs ~0.2 s of a command's
    start-up): rounds of hooking each root onto the smallest root it shares an edge
    with, then pointer jumping until every node points at its root; a root is the
    smallest node of its component.  2–7 rounds on meshes of 100k–1M triangles
    (as fast as scipy's search once scipy is imported); after
    ``COMPONENT_MAX_ROUNDS`` rounds scipy finishes the job.
    """
    i = i0 = np.asarray(i, np.int64)
    j = j0 = np.asarray(j, np.int64)
    parent = np.arange(n)
    for _ in range(COMPONENT_MAX_ROUNDS):
        pi, pj = parent[i], parent[j]
        live = pi != pj                      # edges between different roots
        if not live.any():
            break
        i, j, pi, pj = i[live], j[live], pi[live], pj[live]
        np.minimum.at(parent, np.maximum(pi, pj), np.minimum(pi, pj))   # parent[v] <= v: no cycles
        while True:
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
    else:  # pragma: no cover - no mesh measured needs it
        return _scipy_components(n, i0, j0)
    root = parent == np.arange(n)
    return int(root.sum()), (np.cumsum(root) - 1)[parent]


def _scipy_components(n: int, i: np.ndarray, j: np.ndarray) -> tuple[int, np.ndarray]:
    """:func:`graph_components` by scipy's graph search (same numbering)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    # weak components of the directed graph (no symmetrisation)
    g = coo_matrix((np.ones(len(i), np.int8), (i, j)), shape=(n, n))
    nc, lab = connected_components(g, directed=True, connection="weak")
    first = np.full(nc, n, np.int64)
    np.minimum.at(first, lab, np.arange(n))
    rank = np.empty(nc, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(nc)
    return nc, rank[lab]


def triangle_components(n_points: int, tris: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of triangles (sharing a vertex), numbered 0.. in order of first triangle."""
    tris = np.asarray(tris, np.int64)
    if len(tris) == 0:
        return 0, np.zeros(0, np.int64)
    _, labels = vertex_components(n_points, tris)
    lab = labels[tris[:, 0]]
    uniq, first = np.unique(lab, return_index=True)
    rank = np.empty(len(uniq), np.int64)
    rank[np.argsort(first)] = np.arange(len(uniq))
    remap = np.zeros(labels.max() + 1, np.int64)
    remap[uniq] = rank
    return len(uniq), remap[lab]


def edge_components(tris: np.ndarray, mask: np.ndarray | None = None) -> tuple[int, np.ndarray]:
    """Components of triangles connected through shared *edges* (optionally only
    through edges where ``mask`` is true for both sides)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tris = np.asarray(tris, np.int64)
    m = len(tris)
    if m == 0:
        return 0, np.zeros(0, np.int64)
    info = edge_info(tris)
    tri_of_he = np.repeat(np.arange(m), 3)
    e_sorted, order = sort_with_order(info.halfedge_edge)
    t_sorted = tri_of_he[order]
    same = e_sorted[1:] == e_sorted[:-1]
    a, b = t_sorted[:-1][same], t_sorted[1:][same]
    if mask is not None:
        keep = mask[a] & mask[b]
        a, b = a[keep], b[keep]
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(m, m))
    n, lab = connected_components(g, directed=False)
    uniq, first = np.unique(lab, return_index=True)
    rank = np.empty(len(uniq), np.int64)
    rank[np.argsort(first)] = np.arange(len(uniq))
    return n, rank[lab]


def _triangle_columns(P: np.ndarray, t: np.ndarray):
    """Coordinate columns [axis][corner] of one block ``t`` (3, m) of triangles."""
    return [[P[ax][t[k]] for k in range(3)] for ax in range(3)]


def _cross(b, c):
    """b × c of coordinate columns, component by component as np.cross computes it."""
    x0 = b[1] * c[2]
    x0 -= b[2] * c[1]
    x1 = b[2] * c[0]
    x1 -= b[0] * c[2]
    x2 = b[0] * c[1]
    x2 -= b[1] * c[0]
    return x0, x1, x2


def _triangle_blocks(points: np.ndarray, tris: np.ndarray, fn) -> np.ndarray:
    """``fn(columns)`` of each block of triangles, concatenated (float64 per triangle):
    the chunked, gather-by-column form of the triangle kernels below (no (m, 3, 3)
    gather, no cross-product temporaries, bounded memory)."""
    P = np.ascontiguousarray(np.asarray(points, np.float64).T)
    T = np.asarray(tris)
    if T.dtype.kind not in "iu":
        T = T.astype(np.int64)
    out = np.empty(len(T))
    for lo in range(0, len(T), TET_CHUNK):
        out[lo:lo + TET_CHUNK] = fn(_triangle_columns(P, np.ascontiguousarray(T[lo:lo + TET_CHUNK].T)))
    return out


def _triple(cols):
    """p0 · (p1 × p2), added (0 + 2) + 1 as ``einsum("ij,ij->i")`` does: the same bits."""
    x0, x1, x2 = _cross([cols[ax][1] for ax in range(3)], [cols[ax][2] for ax in range(3)])
    x0 *= cols[0][0]
    x1 *= cols[1][0]
    x2 *= cols[2][0]
    x0 += x2
    x0 += x1
    return x0


def _double_area(cols):
    """|(p1 - p0) × (p2 - p0)|, squares added in order as ``np.linalg.norm(axis=1)``."""
    u = [cols[ax][1] - cols[ax][0] for ax in range(3)]
    v = [cols[ax][2] - cols[ax][0] for ax in range(3)]
    x0, x1, x2 = _cross(u, v)
    x0 *= x0
    x1 *= x1
    x2 *= x2
    x0 += x1
    x0 += x2
    return np.sqrt(x0, out=x0)


def nonzero_rows(w: np.ndarray) -> np.ndarray:
    """``np.any(w != 0, axis=1)`` of an (n, 3) array, by columns (a reduction along the
    rows of a narrow array is several times slower): the points a displacement moves."""
    return (w[:, 0] != 0) | (w[:, 1] != 0) | (w[:, 2] != 0)


def polygon_signed_area(q: np.ndarray) -> float:
    """Signed area of the closed polygon ``q`` (n, 2): positive when it runs counter-clockwise
    (the shoelace sum)."""
    q = np.asarray(q, np.float64)
    return 0.5 * float(np.sum(q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]))


def signed_volume(points: np.ndarray, tris: np.ndarray) -> float:
    return float(_triangle_blocks(points, tris, _triple).sum() / 6.0)


def component_signed_volumes(points, tris, labels, n) -> np.ndarray:
    v = _triangle_blocks(points, tris, _triple) / 6.0
    return np.bincount(labels, weights=v, minlength=n)


def triangle_areas(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Area of each triangle (by blocks of coordinate columns: the bits of
    ``0.5 * norm(cross(p1 - p0, p2 - p0), axis=1)``, 3-5x faster on large surfaces)."""
    return 0.5 * _triangle_blocks(points, tris, _double_area)


def triangle_normals(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    return corner_normals(p[:, 0], p[:, 1], p[:, 2])


def corner_normals(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Unit normals of the triangles with corners ``p0``, ``p1``, ``p2`` (each (m, 3)), 0
    where degenerate: :func:`triangle_normals` on corners a caller has gathered."""
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def tag_areas(points: np.ndarray, tris: np.ndarray, tags: np.ndarray) -> dict[int, float]:
    """{tag: total area of its triangles}."""
    a = triangle_areas(points, tris)
    u, inv = unique_sorted(np.asarray(tags), return_inverse=True)
    return {int(t): float(v) for t, v in zip(u, np.bincount(inv, weights=a, minlength=len(u)))}


def vertex_normals(points: np.ndarray, tris: np.ndarray, weighting: str = "area",
                   at: np.ndarray | None = None) -> np.ndarray:
    """Unit vertex normals, 0 on unreferenced vertices (no NaN on degenerate triangles).

    ``weighting="area"``: the sum of the triangles' area vectors.  ``"angle"``: the
    unit triangle normals weighted by the corner angle at the vertex (libigl's
    ``per_vertex_normals`` with angle weighting, to rounding; numpy, so no libigl
    import): at a crease it bisects the sides, where area weighting leans towards
    the larger triangles.

    ``at``: a point mask; the normals of those points only (0 elsewhere), from the
    triangles touching them, the same bits as the whole computation's (each point's
    sums run over its triangles in the same order)."""
    P = np.asarray(points, np.float64)
    T = np.asarray(tris, np.int64).reshape(-1, 3)
    n = len(P)
    if at is not None:
        at = np.asarray(at, bool)
        touch = at[T[:, 0]] | at[T[:, 1]] | at[T[:, 2]]
        vn = vertex_normals(P, T if touch.all() else T[touch], weighting)
        vn[~at] = 0.0
        return vn
    X = np.take(np.ascontiguousarray(P.T), np.ascontiguousarray(T.T), axis=1)   # (axis, corner, triangle)
    e = [X[:, (k + 1) % 3] - X[:, k] for k in range(3)]                          # edge leaving corner k
    c = e[0]
    d = -e[2]
    fn = np.stack([c[1] * d[2] - c[2] * d[1], c[2] * d[0] - c[0] * d[2], c[0] * d[1] - c[1] * d[0]])  # 2 × area × normal
    if weighting == "area":
        w = [fn] * 3
    elif weighting == "angle":
        dbl = np.sqrt(fn[0] * fn[0] + fn[1] * fn[1] + fn[2] * fn[2])
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(dbl > 0, fn / dbl, 0.0)
        w = []
        for k in range(3):  # the corner angle: atan2(|a × b|, a · b) of the two edges at corner k
            a, b = e[k], -e[(k + 2) % 3]
            dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
            w.append(unit * np.arctan2(dbl, dot))
    else:
        raise ValueError(f"unknown normal weighting {weighting!r}")
    vn = np.empty((n, 3))
    for ax in range(3):
        vn[:, ax] = sum(np.bincount(T[:, k], w[k][ax], n) for k in range(3))
    norm = np.sqrt(np.einsum("ij,ij->i", vn, vn))[:, None]
    return np.divide(vn, norm, out=np.zeros_like(vn), where=(norm > 0) & np.isfinite(norm))


#: tetrahedra per block of the chunked tet kernels: the gathered coordinates of one
#: block (12 arrays) stay in cache and no (T, 4, 3) temporary is made
TET_CHUNK = 1 << 15


def tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume of each tetrahedron: (p1 - p0) · ((p2 - p0) × (p3 - p0)) / 6.

    By blocks of coordinate columns (no (T, 4, 3) gather, no cross-product
    temporaries: 5-8x faster on millions of tets, bounded memory); the same
    operations in the same order as ``einsum("ij,ij->i", a, cross(b, c)) / 6`` (which adds
    the three products as (0 + 2) + 1), so the same bits."""
    P = np.ascontiguousarray(np.asarray(points, np.float64).T)
    T = np.asarray(tets)
    if T.dtype.kind not in "iu":
        T = T.astype(np.int64)
    out = np.empty(len(T))
    for lo in range(0, len(T), TET_CHUNK):
        out[lo:lo + TET_CHUNK] = _tet_volumes_block(P, np.ascontiguousarray(T[lo:lo + TET_CHUNK].T))[0]
    return out


def _tet_volumes_block(P: np.ndarray, t: np.ndarray):
    """(signed volumes, coordinate columns [axis][corner]) of one block ``t`` (4, m)."""
    cols = [[P[ax][t[k]] for k in range(4)] for ax in range(3)]
    a = [cols[ax][1] - cols[ax][0] for ax in range(3)]
    b = [cols[ax][2] - cols[ax][0] for ax in range(3)]
    c = [cols[ax][3] - cols[ax][0] for ax in range(3)]
    x0, x1, x2 = _cross(b, c)
    x0 *= a[0]
    x1 *= a[1]
    x2 *= a[2]
    x0 += x2  # (0 + 2) + 1: the order numpy's einsum adds three products in
    x0 += x1
    x0 /= 6.0
    return x0, cols, (a, b, c)


def tet_boundary_faces(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Faces used by exactly one tetrahedron (outward oriented) and the count of
    faces used by more than two (non-conforming)."""
    tets = np.asarray(tets, np.int64)
    # outward faces of a positively oriented tet (0,1,2,3)
    f = tets[:, [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2]].reshape(-1, 3)
    counts, inv = row_groups(np.sort(f, axis=1))
    return f[counts[inv] == 1], np.flatnonzero(counts > 2)


def row_groups(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(counts per distinct row, group id per row) of an integer array by one
    lexsort (``np.unique(axis=0)`` is slow on millions of rows)."""
    rows = np.asarray(rows)
    if len(rows) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    k = rows.shape[1]
    lo, hi = (int(rows.min()), int(rows.max())) if rows.dtype.kind in "iu" else (-1, 0)
    bits = max(hi, 1).bit_length()
    if lo >= 0 and k * bits <= 63:  # pack each row into one int64 (order-preserving): one argsort
        key = rows[:, 0].astype(np.int64)
        for j in range(1, k):
            key <<= bits
            key |= rows[:, j]
        order = np.argsort(key)
        ks = key[order]
        first = np.r_[True, ks[1:] != ks[:-1]]
    else:
        order = np.lexsort(rows.T[::-1])
        r = rows[order]
        first = np.r_[True, (r[1:] != r[:-1]).any(1)]
    gid = np.cumsum(first) - 1
    inv = np.empty(len(rows), np.int64)
    inv[order] = gid
    counts = np.diff(np.r_[np.flatnonzero(first), len(rows)])
    return counts, inv


def winding_numbers(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray,
                    chunk: int = 1 << 14) -> np.ndarray:
    """Generalised winding numbers of query points with respect to a triangle surface
    (exact solid angles, van Oosterom–Strackee), vectorised over the triangles.
    Meant for a handful of queries (the cost is queries × triangles).

    Coordinates as 1-D rows per corner and axis, in cache-sized chunks of
    triangles: 4 queries on 1M triangles 0.16 s (0.77 s with (m, 3) arrays,
    ``np.cross`` and ``np.linalg.norm``)."""
    P = np.ascontiguousarray(np.asarray(points, np.float64).T)
    T = np.asarray(triangles, np.int64).reshape(-1, 3)
    Q = np.asarray(queries, np.float64).reshape(-1, 3)
    out = np.zeros(len(Q))
    for lo in range(0, len(T), chunk):
        X = np.take(P, np.ascontiguousarray(T[lo:lo + chunk].T), axis=1)   # (axis, corner, triangle)
        for i, q in enumerate(Q):  # a handful of queries
            ax, ay, az = X[0, 0] - q[0], X[1, 0] - q[1], X[2, 0] - q[2]
            bx, by, bz = X[0, 1] - q[0], X[1, 1] - q[1], X[2, 1] - q[2]
            cx, cy, cz = X[0, 2] - q[0], X[1, 2] - q[1], X[2, 2] - q[2]
            la = np.sqrt(ax * ax + ay * ay + az * az)
            lb = np.sqrt(bx * bx + by * by + bz * bz)
            lc = np.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (bx * cx + by * cy + bz * cz) * la
                   + (cx * ax + cy * ay + cz * az) * lb)
            out[i] += float(np.arctan2(det, den).sum())
    return out / (2.0 * np.pi)


def _ray_frame() -> np.ndarray:
    """The ray of :class:`RayFrame`: a direction no mesh is aligned with (a structured
    mesh's vertices and edges lie in axis planes), and two unit vectors across it (rows
    e1, e2, d; a few microseconds, once per frame)."""
    d = np.array([0.8090169943749475, 0.4817536741017153, 0.3368898533922201])
    d /= np.linalg.norm(d)
    e1 = np.cross(d, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return np.stack([e1, e2, d])


#: relative size of a rounding-error bound, far above the error of the few operations of
#: one edge or crossing test (~1e-15): below it a test counts as undecided
RAY_TOLERANCE = 1e-11


class RayFrame:
    """The points in the frame of the ray (u, v across it, t along it), each point's
    coordinates computed once: the surfaces the rays cross are the points' images, with
    the same connectivity, so their crossing counts are exact winding numbers of those
    images (which are within rounding of the surfaces)."""

    def __init__(self, points: np.ndarray):
        F = _ray_frame()
        P = np.asarray(points, np.float64)
        cols = [P[:, ax] for ax in range(3)]

        def along(f):   # elementwise (a matrix-vector product would start the BLAS threads)
            x = cols[0] * f[0]
            x += cols[1] * f[1]
            x += cols[2] * f[2]
            return x

        self.u, self.v, self.t = (along(F[k]) for k in range(3))

    def spans(self, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(min u, max u) of each triangle of ``tris``."""
        cu = [np.take(self.u, np.ascontiguousarray(tris[:, k])) for k in range(3)]
        return np.minimum(np.minimum(cu[0], cu[1]), cu[2]), np.maximum(np.maximum(cu[0], cu[1]), cu[2])

    def winding(self, tris: np.ndarray, spans, q: int) -> int | None:
        """The winding number about the point ``q`` (a point id) of the closed, manifold,
        consistently oriented surface ``tris``, as the signed count of the triangles the
        ray from ``q`` crosses, or None when some test is within rounding of its limit
        (the ray near an edge or a vertex, ``q`` near a crossed triangle)."""
        u, v, t = self.u, self.v, self.t
        qu, qv, qt = u[q], v[q], t[q]
        umin, umax = spans
        cand = np.flatnonzero((umin <= qu) & (umax >= qu))      # exact: min/max of the same values
        if len(cand) == 0:
            return 0
        tc = tris[cand]
        cv = [np.take(v, tc[:, k]) - qv for k in range(3)]
        keep = (np.minimum(np.minimum(cv[0], cv[1]), cv[2]) <= 0) & (np.maximum(np.maximum(cv[0], cv[1]), cv[2]) >= 0)
        if not keep.any():
            return 0
        tc = tc[keep]
        cv = [x[keep] for x in cv]
        cu = [np.take(u, tc[:, k]) - qu for k in range(3)]
        ct = [np.take(t, tc[:, k]) - qt for k in range(3)]
        tol = RAY_TOLERANCE
        # edge functions of the origin (the ray) against the projected edges k -> k+1
        e, bound = [], []
        for k in range(3):
            a, b = k, (k + 1) % 3
            e.append(cu[a] * cv[b] - cv[a] * cu[b])
            bound.append(tol * (np.abs(cu[a]) + np.abs(cv[a])) * (np.abs(cu[b]) + np.abs(cv[b])))
        undecided = np.zeros(len(tc), bool)
        for k in range(3):
            undecided |= np.abs(e[k]) <= bound[k]
        pos = (e[0] > 0) & (e[1] > 0) & (e[2] > 0)
        neg = (e[0] < 0) & (e[1] < 0) & (e[2] < 0)
        inside = pos | neg
        # where the ray meets the triangle's plane, along it: the barycentric combination
        # (e opposite each corner) of the corners' t, times twice the projected area
        d = e[1] * ct[0] + e[2] * ct[1] + e[0] * ct[2]
        # its error: that of each product, and each edge function's (under its bound)
        dbound = (tol * (np.abs(e[1] * ct[0]) + np.abs(e[2] * ct[1]) + np.abs(e[0] * ct[2]))
                  + bound[1] * np.abs(ct[0]) + bound[2] * np.abs(ct[1]) + bound[0] * np.abs(ct[2]))
        undecided |= inside & (np.abs(d) <= dbound)
        if undecided.any():
            return None
        # ahead of q: d has the sign of the area; the crossing counts the area's sign (the
        # normal's component along the ray: +1 leaving an outward-oriented surface)
        ahead_pos = pos & (d > 0)
        ahead_neg = neg & (d < 0)
        return int(ahead_pos.sum()) - int(ahead_neg.sum())


def nesting_depths(points: np.ndarray, tris: np.ndarray, labels: np.ndarray, n: int,
                   closed: np.ndarray, samples: int = 9, watertight: bool = False) -> np.ndarray:
    """For each closed component, how many other closed components enclose it
    (all of a sample of its vertices inside, by winding number).  Overlapping or
    side-by-side components are not nested.

    ``watertight``: the closed components are manifold and consistently oriented (no
    edge in more than two triangles, none traversed twice the same way): their winding
    numbers are then integers, counted along a ray (:class:`RayFrame`: a few dozen
    triangles tested per query, ~20x cheaper than the solid angles of all of them), the
    solid angles deciding only a query whose ray count is within rounding of a limit."""
    depth = np.zeros(n, np.int64)
    ids = np.flatnonzero(closed)
    if len(ids) < 2:
        return depth
    tri_sets = {c: np.compress(labels == c, tris, axis=0) for c in ids}   # (tris[mask]: the same rows, 3x faster)
    frame = RayFrame(points) if watertight else None
    spans = {}

    def inside(j, q) -> np.ndarray:
        """|winding number| > 0.5 of the points ``q`` (ids) about component j."""
        out = np.zeros(len(q), bool)
        rest = []
        for k, p in enumerate(q):
            w = None
            if frame is not None:
                if j not in spans:
                    spans[j] = frame.spans(tri_sets[j])
                w = frame.winding(tri_sets[j], spans[j], int(p))
            if w is None:
                rest.append(k)
            else:
                out[k] = abs(w) > 0.5
        if rest:
            out[rest] = np.abs(winding_numbers(points, tri_sets[j], points[q[rest]])) > 0.5
        return out

    for i in ids:  # a loop over components
        t = tri_sets[i]   # corners of evenly spaced triangles (no sort of the component's vertices)
        pick = np.linspace(0, 3 * len(t) - 1, min(samples, 3 * len(t))).astype(np.int64)
        q = t.reshape(-1)[pick]
        for j in ids:
            if j == i:
                continue
            # one sample first: a component outside j (the common case) costs one query
            if not inside(j, q[:1])[0]:
                continue
            if inside(j, q[1:]).all():
                depth[i] += 1
    return depth


def triangle_pairs(tris: np.ndarray, n_points: int):
    """(a, b, edge key) for every pair of triangles sharing an edge (one sort: of the keys
    with the half-edge packed below them, :func:`sort_with_order`, ~3x cheaper than an
    argsort at 1M triangles; stable, so ``a`` is the triangle of the lower half-edge;
    which of two triangles comes first does not matter to the callers)."""
    key, _ = edge_keys(tris, n_points)
    ks, order = sort_with_order(key)
    same = np.flatnonzero(ks[1:] == ks[:-1])
    ts = order // 3
    return ts[same], ts[same + 1], ks[same]


#: rounds of :func:`split_long_edges` at most (each halves the longest edges it can; a
#: 13 mm fan spoke split down to 3 mm needs 3, its neighbours' bisections a few more)
SPLIT_MAX_ROUNDS = 100


def split_long_edges(points: np.ndarray, tris: np.ndarray, tags: np.ndarray, max_length,
                     frozen_edges: np.ndarray | None = None, point_values=()):
    """Bisect the interior manifold edges longer than ``max_length`` at their midpoints
    until none is left (longest-edge bisection: each round splits every edge that is the
    longest long edge of both its triangles, each triangle in two): the surface is the
    same point set, only with more triangles, each child keeping its parent's tag and
    orientation.  ``max_length``: a length, or one per point (an edge's limit is the
    mean of its ends'; a new point's is the mean of its edge's).  Boundary, non-manifold
    and inconsistently oriented edges, and ``frozen_edges`` (k, 2), are never split (a
    triangle whose longest edge is one still has its other edges split).  The original
    points keep their ids; new points are appended.  ``point_values``: arrays of one
    value (or row) per point, extended the same way (the mean of the edge's ends).

    Returns ``(points, triangles, tags, values)``."""
    P = np.asarray(points, np.float64)
    F = np.asarray(tris, np.int64).reshape(-1, 3)
    G = np.asarray(tags)
    vals = [np.asarray(v) for v in point_values]
    per_point = np.ndim(max_length) > 0
    lim = np.asarray(max_length, np.float64)
    frozen_key = None
    if frozen_edges is not None and len(frozen_edges):
        fe = np.sort(np.asarray(frozen_edges, np.int64).reshape(-1, 2), 1)
        frozen_key = unique_sorted(fe[:, 0] * np.int64(len(P)) + fe[:, 1])
    n0 = len(P)   # the frozen keys are of original points, which keep their ids
    copied = False
    for _ in range(SPLIT_MAX_ROUNDS):
        b = np.roll(F, -1, axis=1)                      # half-edge k of a triangle: (F[k], F[k+1])
        d = P[b] - P[F]
        L = np.sqrt(np.einsum("tki,tki->tk", d, d))
        thr = 0.5 * (lim[F] + lim[b]) if per_point else lim
        act = np.flatnonzero((L > thr).any(1))
        if not len(act):
            break
        sub = F[act]
        info = edge_info(sub)
        he = info.halfedge_edge.reshape(-1, 3)
        ok = (L[act] > (thr[act] if per_point else thr)) & (info.counts[he] == 2) & ~info.inconsistent[he]
        if frozen_key is not None:
            e = info.edges[he]
            old = (e < n0).all(-1)
            ok &= ~(old & np.isin(e[..., 0] * np.int64(n0) + e[..., 1], frozen_key))
        if not ok.any():
            break
        # each triangle's pick: its longest splittable edge, ties broken by edge id (a global
        # order, so the longest edge of all is the pick of both its triangles: every round splits)
        cand = np.flatnonzero(ok.ravel())
        rank = np.full(ok.size, -1, np.int64)
        order = np.lexsort((he.ravel()[cand], L[act].ravel()[cand]))
        rank[cand[order]] = np.arange(len(cand))
        k = np.argmax(rank.reshape(-1, 3), axis=1)
        has = ok[np.arange(len(act)), k]
        t, k = np.flatnonzero(has), k[has]
        ce = he[t, k]
        chosen = np.bincount(ce, minlength=len(info.edges))[ce] == 2
        t, k, ce = act[t[chosen]], k[chosen], ce[chosen]
        ids, inv = unique_sorted(ce, return_inverse=True)
        ends = info.edges[ids]
        mid = len(P) + inv
        P = np.vstack([P, 0.5 * (P[ends[:, 0]] + P[ends[:, 1]])])
        if per_point:
            lim = np.concatenate([lim, 0.5 * (lim[ends[:, 0]] + lim[ends[:, 1]])])
        vals = [np.concatenate([v, 0.5 * (v[ends[:, 0]] + v[ends[:, 1]])]) for v in vals]
        A, B, C = F[t, k], F[t, (k + 1) % 3], F[t, (k + 2) % 3]
        if not copied:
            F, G, copied = F.copy(), G.copy(), True
        F[t] = np.stack([A, mid, C], 1)
        F = np.vstack([F, np.stack([mid, B, C], 1)])
        G = np.concatenate([G, G[t]])
    return P, F, G, vals
