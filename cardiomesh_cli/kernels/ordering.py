"""Fill-reducing orderings for sparse Cholesky from vertex coordinates.

:func:`geometric_nested_dissection` is a vectorised nested dissection of a mesh
graph: recursive coordinate bisection of each part at the median of its longest
extent, the vertex separator of a cut being the cut vertices of one half (those
with an edge to the other half; of the half where they are fewer): removing them
disconnects the halves.  Every part's separator is numbered after both of its
halves (post-order of the dissection tree), and inside the leaves (about
:data:`LEAF_SIZE` vertices) the vertices are sorted along the leaf's longest
extent.  Measured on the 1.15M-tetrahedron Laplacian of the paper-scale
biventricular pipeline (225k unknowns): CHOLMOD's default AMD gives 123M
nonzeros in L and ~300 Gflop (Σ column count²), this ordering 98M and ~160 Gflop
(numeric factorisation 7.5–8.3 s → 4.2–4.6 s), in 0.6–0.9 s.  (Cutting at the
principal axis of each part instead: 188 Gflop; the best of the three coordinate
axes per part: 161 Gflop at twice the cost.)  Work per level is a few sorts of
the vertices and edges; the Python loop is over the levels only.

Also measured, not adopted: choosing per part the cut position among quantiles
0.35–0.65 with the smallest separator (top 8 levels: 148 Gflop, −8 %, for +0.5 s
of ordering: no net gain over three factorisations); CHOLMOD's options
(``supernodal=0``, simplicial: 50 s instead of 2.3 s; ``postorder=False``: no
change).  The three LDRB factorisations cannot share one symbolic analysis (their
unknowns differ: 225k, 144k, 186k of 230k vertices; keeping the Dirichlet
vertices as identity rows would factor all 230k each time): they share the
ordering instead, computed once on the whole mesh and restricted to each set
(a separator of the whole graph stays one of every subgraph).  On triangle
surfaces (Laplace–Beltrami) AMD is faster (1M triangles: 2.2 s vs 2.9 s; 100k:
0.10 vs 0.16 s), so only the tetrahedral solves use this ordering.
"""

from __future__ import annotations

import numpy as np

#: leaves of the dissection hold about this many vertices
LEAF_SIZE = 64


def _axis_ranks(X: np.ndarray) -> np.ndarray:
    """(3, n): the rank of every vertex along each coordinate axis (ties by vertex id)."""
    n = len(X)
    R = np.empty((3, n), np.int64)
    for d in range(3):
        R[d, np.argsort(X[:, d], kind="stable")] = np.arange(n)
    return R


def _longest_axis_rank(X: np.ndarray, part: np.ndarray, active: np.ndarray, nparts: int,
                       R: np.ndarray | None = None):
    """For the active vertices: (their ids, their part, rank of the vertex within its
    part along the part's longest extent, part size).  ``R``: :func:`_axis_ranks` of X.

    The order along an axis is the vertices' global rank on it (ties by vertex id, as
    a stable sort of the coordinates gives), so one integer sort per level orders
    every part at once (``np.lexsort`` by part and coordinate: 2× longer)."""
    from .topology import sort_with_order

    if R is None:
        R = _axis_ranks(X)
    idx = np.flatnonzero(active)
    p = part[idx]
    lo = np.full((nparts, 3), np.inf)
    hi = np.full((nparts, 3), -np.inf)
    for d in range(3):
        np.minimum.at(lo[:, d], p, X[idx, d])
        np.maximum.at(hi[:, d], p, X[idx, d])
    ax = np.argmax(hi - lo, axis=1)                       # longest extent per part
    key = p * R.shape[1] + R[ax[p], idx]                  # by part, then along its axis
    _, order = sort_with_order(key)
    size = np.bincount(p, minlength=nparts)
    start = np.concatenate([[0], np.cumsum(size)[:-1]])
    rank = np.empty(len(idx), np.int64)
    rank[order] = np.arange(len(idx)) - start[p[order]]
    return idx, p, rank, size


def _dissection(X: np.ndarray, rows: np.ndarray, cols: np.ndarray, levels: int):
    """(part, depth, within) per vertex: the dissection-tree node of each vertex (its
    depth, ``levels`` for a leaf, and its index within that depth) and its rank along
    its leaf's longest extent (0 for separator vertices)."""
    from .topology import unique_sorted

    n = len(X)
    rows = np.asarray(rows, np.int64)
    cols = np.asarray(cols, np.int64)
    keep = rows != cols
    rows, cols = rows[keep], cols[keep]
    part = np.zeros(n, np.int64)        # index of the part within its level
    depth = np.full(n, levels, np.int64)  # separator vertices: the depth at which they were cut
    active = np.ones(n, bool)
    R = _axis_ranks(X) if levels else None
    for lev in range(levels):
        nparts = 1 << lev
        both = active[rows] & active[cols]
        rows, cols = rows[both], cols[both]       # edges with an end cut earlier never matter again
        idx, p, rank, size = _longest_axis_rank(X, part, active, nparts, R)
        part[idx] = 2 * p + (rank >= size[p] // 2)
        # the cut: edges between the halves of one part
        pa, pb = part[rows], part[cols]
        cross = np.flatnonzero(pa != pb)
        pa = pa[cross]
        lo_end = np.where(pa & 1, cols[cross], rows[cross])
        hi_end = np.where(pa & 1, rows[cross], cols[cross])
        # per part, the side whose cut vertices are fewer is its separator
        cnt_lo = np.bincount(part[unique_sorted(lo_end)] >> 1, minlength=nparts)
        cnt_hi = np.bincount(part[unique_sorted(hi_end)] >> 1, minlength=nparts)
        s = np.where((cnt_hi <= cnt_lo)[pa >> 1], hi_end, lo_end)
        active[s] = False
        depth[s] = lev
        part[s] >>= 1                                      # a separator belongs to its parent part
    # inside the leaves: along the leaf's longest extent (locality)
    leaf = active
    if levels and leaf.any():
        idx, p, rank, _ = _longest_axis_rank(X, part, leaf, 1 << levels, R)
        within = np.zeros(n, np.int64)
        within[idx] = rank
    else:
        within = np.zeros(n, np.int64)
        within[leaf] = np.argsort(np.argsort(X[leaf, 0], kind="stable"), kind="stable")
    return part, depth, within


def geometric_nested_dissection(points: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                                levels: int | None = None) -> np.ndarray:
    """A fill-reducing permutation ``perm`` (``perm[k]`` = the vertex eliminated k-th)
    of the graph on ``len(points)`` vertices with edges ``(rows[e], cols[e])``.

    ``levels`` bisections (default: until the leaves hold about :data:`LEAF_SIZE`
    vertices).  Exact for any graph (every vertex appears once); the quality
    depends on the edges being short compared with the parts (a mesh).
    """
    X = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    n = len(X)
    if n == 0:
        return np.zeros(0, np.int64)
    if levels is None:
        levels = max(0, int(np.ceil(np.log2(max(n / LEAF_SIZE, 1.0)))))
    part, depth, within = _dissection(X, rows, cols, levels)
    # post-order key: a node at depth d with index q ends at leaf (q + 1)·2^(L−d) − 1;
    # among nodes ending at one leaf the deeper come first
    end = (part + 1) * (np.int64(1) << (levels - depth)) - 1
    key = end * (levels + 1) + (levels - depth)
    return np.lexsort((within, key)).astype(np.int64)


__all__ = ["geometric_nested_dissection", "LEAF_SIZE"]
