"""Triangle–triangle intersection queries, vectorised with a uniform grid.

open3d's ``is_self_intersecting`` is quadratic (40 s at 180k triangles here);
this broad phase (grid of triangle bounding boxes) plus a vectorised exact
narrow phase (segment–triangle tests both ways) is near-linear.

Pairs of triangles sharing a vertex are treated as neighbours and not tested
(an intersection that also shares a vertex is not detected); coplanar overlaps
are not detected either.
"""

from __future__ import annotations

import numpy as np

from .topology import unique_sorted


def _grid_candidates(lo: np.ndarray, hi: np.ndarray, cell: float, origin: np.ndarray,
                     tris: np.ndarray | None = None):
    """Candidate pairs (i < j) of boxes that share a grid cell and overlap.

    With ``tris`` given, pairs of triangles sharing a vertex are dropped too.
    """
    ilo = np.floor((lo - origin) / cell).astype(np.int64)
    ihi = np.floor((hi - origin) / cell).astype(np.int64)
    span = ihi - ilo + 1
    count = span.prod(1)
    owner = np.repeat(np.arange(len(lo)), count)
    start = np.repeat(np.cumsum(count) - count, count)
    local = np.arange(count.sum()) - start
    sx, sy = np.repeat(span[:, 0], count), np.repeat(span[:, 1], count)
    ox = local % sx
    oy = (local // sx) % sy
    oz = local // (sx * sy)
    dims = ihi.max(0) + 2
    key = ((np.repeat(ilo[:, 0], count) + ox) * dims[1] + np.repeat(ilo[:, 1], count) + oy) * dims[2] \
        + np.repeat(ilo[:, 2], count) + oz
    order = np.argsort(key, kind="stable")
    key, owner = key[order], owner[order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(key)) + 1])
    sizes = np.diff(np.concatenate([starts, [len(key)]]))
    m = np.int64(len(lo))
    loc = [np.ascontiguousarray(lo[:, ax]) for ax in range(3)]
    hic = [np.ascontiguousarray(hi[:, ax]) for ax in range(3)]
    keys = []
    # groups of size k give k(k-1)/2 pairs; generate per size class (few classes), filter early.
    # A pair of overlapping boxes shares every cell its overlap box touches: it is kept
    # only in the cell holding the overlap's lower corner, so each pair is met once
    # and no sort of the (tens of millions of) raw pairs is needed.
    for k in np.unique(sizes):
        if k < 2:
            continue
        gs = starts[sizes == k]
        a, b = np.triu_indices(int(k), 1)
        step = max(1, 4_000_000 // len(a))
        for s0 in range(0, len(gs), step):
            g = gs[s0:s0 + step]
            i = owner[g[:, None] + a[None, :]].ravel()
            j = owner[g[:, None] + b[None, :]].ravel()
            gk = np.repeat(key[g], len(a))
            # box overlap axis by axis on 1-D columns, each test on the survivors only
            for ax in range(3):
                ok = (loc[ax][i] <= hic[ax][j]) & (loc[ax][j] <= hic[ax][i])
                i, j, gk = i[ok], j[ok], gk[ok]
            ck = np.zeros(len(i), np.int64)
            for ax in range(3):
                c = np.floor((np.maximum(loc[ax][i], loc[ax][j]) - origin[ax]) / cell).astype(np.int64)
                ck = ck * dims[ax] + c if ax else c
            ok = ck == gk
            i, j = i[ok], j[ok]
            if tris is not None and len(i):
                ti, tj = tris[i], tris[j]
                ok = ~(ti[:, :, None] == tj[:, None, :]).any((1, 2))
                i, j = i[ok], j[ok]
            keys.append(np.minimum(i, j) * m + np.maximum(i, j))
    if not keys:
        return np.zeros((0, 2), np.int64)
    u = unique_sorted(np.concatenate(keys))
    return np.stack([u // m, u % m], 1)


def _segments_hit_triangles(p0, p1, a, b, c, eps=1e-12):
    """Vectorised Möller–Trumbore: does segment p0→p1 cross triangle abc (interior)?"""
    d = p1 - p0
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > eps * np.maximum(scale, 1e-300)
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = p0 - a
    u = np.einsum("ij,ij->i", s, h) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    tol = 1e-9
    return ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (t >= -tol) & (t <= 1 + tol)


def _pairs_intersect(P: np.ndarray, T: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    hit = np.zeros(len(ta), bool)
    for X, Y in ((ta, tb), (tb, ta)):
        A, B, C = P[T[Y, 0]], P[T[Y, 1]], P[T[Y, 2]]
        for i, j in ((0, 1), (1, 2), (2, 0)):
            hit |= _segments_hit_triangles(P[T[X, i]], P[T[X, j]], A, B, C)
    return hit


def intersecting_pairs(P: np.ndarray, T: np.ndarray, candidates: np.ndarray, chunk: int = 2_000_000) -> np.ndarray:
    out = []
    for s in range(0, len(candidates), chunk):
        c = candidates[s:s + chunk]
        out.append(c[_pairs_intersect(P, T, c[:, 0], c[:, 1])])
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


def _cell_size(P, T) -> float:
    e = P[T[:, 1]] - P[T[:, 0]]
    mean_edge = float(np.linalg.norm(e, axis=1).mean()) if len(T) else 1.0
    return max(mean_edge * 1.5, 1e-12)


def self_intersecting_pairs(points: np.ndarray, tris: np.ndarray, max_pairs: int | None = None) -> np.ndarray:
    """(k, 2) pairs of triangle ids that cross each other (not merely touching neighbours)."""
    P = np.ascontiguousarray(points, np.float64)
    T = np.ascontiguousarray(tris, np.int64)
    if len(T) < 2:
        return np.zeros((0, 2), np.int64)
    tp = P[T]
    lo, hi = tp.min(1), tp.max(1)
    cand = _grid_candidates(lo, hi, _cell_size(P, T), lo.min(0), T)
    if len(cand) == 0:
        return cand
    return intersecting_pairs(P, T, cand)


def surfaces_intersect(p1, t1, p2, t2) -> np.ndarray:
    """Pairs (i in surface 1, j in surface 2) of crossing triangles."""
    P = np.vstack([p1, p2])
    T = np.vstack([t1, np.asarray(t2) + len(p1)])
    tp = P[T]
    lo, hi = tp.min(1), tp.max(1)
    cand = _grid_candidates(lo, hi, _cell_size(P, T), lo.min(0))
    n1 = len(t1)
    cand = cand[(cand[:, 0] < n1) & (cand[:, 1] >= n1)]
    hits = intersecting_pairs(P, T, cand)
    hits[:, 1] -= n1
    return hits
