"""Distances from points to a surface, a polyline or a closed ring.

* :func:`point_surface_distance`: libigl's AABB queries; the sign (positive
  outside, negative inside) from the angle-weighted pseudonormal of the closest
  feature, as the paper does with VTK.  libigl holds the GIL, so large query sets
  are split over the cores in forked worker processes.
* :func:`point_polyline_distance` / :func:`point_ring_distance`: vectorised
  point-segment distances with a KD-tree broad phase on the segment midpoints
  and an exactness test (a closer segment cannot be outside the candidates),
  escalating the candidate count for the few points that fail it.  Memory is
  bounded by processing the queries in chunks.
"""

from __future__ import annotations


import numpy as np

from ..errors import InputError
from .parallel import n_workers, ranges, forked_fill, process_workers

#: below this many queries one process is used (forking costs ~50 ms)
PARALLEL_MIN_QUERIES = 150_000


def _igl_distance(P, V, F, sign_type: str):
    """(S, I, C) from libigl.  Unsigned: the squared distances of the same AABB walk
    (``point_mesh_squared_distance``) and their square roots — what
    ``signed_distance(..., UNSIGNED)`` returns, bit for bit, ~10% sooner."""
    import igl

    if sign_type == "SIGNED_DISTANCE_TYPE_UNSIGNED":
        sq, I, C = igl.point_mesh_squared_distance(P, V, F)
        return np.sqrt(np.asarray(sq, np.float64)), np.asarray(I), np.asarray(C)
    S, I, C, _ = igl.signed_distance(P, V, F, sign_type=getattr(igl, sign_type))
    return np.asarray(S), np.asarray(I), np.asarray(C)


def point_surface_distance(points, surf_points, surf_tris, signed: bool = False, workers: int | None = None):
    """Distance from each point to a triangle surface.

    Returns ``(d, closest, face)``: (n,) distances (signed: positive outside,
    negative inside, by the pseudonormal of the closest feature; the reference
    must then be consistently oriented with outward normals), (n, 3) closest
    points and (n,) the index of the closest triangle.
    """
    import igl  # noqa: F401  once here: a forked worker would import it again (~0.25 s)

    P = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    V = np.ascontiguousarray(surf_points, np.float64).reshape(-1, 3)
    F = np.ascontiguousarray(surf_tris, np.int64).reshape(-1, 3)
    n = len(P)
    if n == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64)
    if len(F) == 0:
        raise InputError("the reference surface has no triangles")
    sign_type = "SIGNED_DISTANCE_TYPE_PSEUDONORMAL" if signed else "SIGNED_DISTANCE_TYPE_UNSIGNED"
    workers = process_workers() if workers is None and n >= PARALLEL_MIN_QUERIES else (workers or 1)
    if workers <= 1 or n < PARALLEL_MIN_QUERIES:
        S, I, C = _igl_distance(P, V, F, sign_type)
        return np.asarray(S, np.float64), np.asarray(C, np.float64), np.asarray(I, np.int64)
    def run(share, out):  # columns: distance, closest triangle, closest point
        lo, hi = share
        S, I, C = _igl_distance(P[lo:hi], V, F, sign_type)
        out[lo:hi, 0], out[lo:hi, 1], out[lo:hi, 2:] = S, I, C

    R = forked_fill(n, 5, ranges(n, workers), run)
    return R[:, 0], np.ascontiguousarray(R[:, 2:]), R[:, 1].astype(np.int64)


def _segment_distance(P, A, B):
    """Point-segment distances, P/A/B broadcastable (..., 3). Returns (d2, closest)."""
    AB = B - A
    L2 = np.einsum("...i,...i->...", AB, AB)
    t = np.einsum("...i,...i->...", P - A, AB)
    t = np.divide(t, L2, out=np.zeros_like(t), where=L2 > 0)
    np.clip(t, 0.0, 1.0, out=t)
    C = A + t[..., None] * AB
    D = P - C
    return np.einsum("...i,...i->...", D, D), C


def point_polyline_distance(points, poly_points, segments, upper_bound: float | None = None,
                            workers: int | None = None, return_index: bool = False):
    """Unsigned distance from each point to a set of segments.

    ``segments`` is (k, 2) indices into ``poly_points``.  Returns ``(d, closest)``,
    with ``return_index`` also the row of ``segments`` the closest point lies on
    (-1 where there is none).
    Exact: libigl's AABB tree over the segments (edges are simplices to it),
    split over the cores for large query sets.  With ``upper_bound``, points
    farther than it get ``inf`` (closest NaN) after a KD-tree pre-filter — fast
    when only a neighbourhood matters.
    """
    import igl

    P = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    X = np.ascontiguousarray(poly_points, np.float64).reshape(-1, 3)
    seg = np.asarray(segments, np.int64).reshape(-1, 2)
    n = len(P)
    if len(seg) == 0:
        raise InputError("the reference polyline has no segments")
    L = np.linalg.norm(X[seg[:, 0]] - X[seg[:, 1]], axis=1)
    rows = np.arange(len(seg))
    if (L > 0).any():
        seg, rows = seg[L > 0], rows[L > 0]
    seg = np.ascontiguousarray(seg, np.int64)
    d = np.full(n, np.inf)
    closest = np.full((n, 3), np.nan)
    which = np.full(n, -1, np.int64)
    sel = np.arange(n)
    if upper_bound is not None and n:
        from scipy.spatial import cKDTree

        mid = 0.5 * (X[seg[:, 0]] + X[seg[:, 1]])
        half = 0.5 * float(np.linalg.norm(X[seg[:, 0]] - X[seg[:, 1]], axis=1).max())
        md0, _ = cKDTree(mid).query(P, k=1, distance_upper_bound=float(upper_bound) + half, workers=n_workers())
        sel = np.flatnonzero(np.isfinite(md0))
    if sel.size == 0:
        return (d, closest, which) if return_index else (d, closest)
    Q = np.ascontiguousarray(P[sel])
    workers = process_workers() if workers is None and len(Q) >= PARALLEL_MIN_QUERIES else (workers or 1)
    if workers <= 1 or len(Q) < PARALLEL_MIN_QUERIES:
        sq, i, c = igl.point_mesh_squared_distance(Q, X, seg)
        sq, c, i = np.asarray(sq), np.asarray(c), np.asarray(i, np.int64)
    else:
        def run(share, out):  # columns: squared distance, closest segment, closest point
            lo, hi = share
            sq_, i_, c_ = igl.point_mesh_squared_distance(Q[lo:hi], X, seg)
            out[lo:hi, 0], out[lo:hi, 1], out[lo:hi, 2:] = sq_, i_, c_

        R = forked_fill(len(Q), 5, ranges(len(Q), workers), run)
        sq, i, c = R[:, 0], R[:, 1].astype(np.int64), R[:, 2:]
    dd = np.sqrt(np.maximum(sq, 0.0))
    if upper_bound is not None:
        within = dd <= upper_bound
        sel, dd, c, i = sel[within], dd[within], c[within], i[within]
    d[sel] = dd
    closest[sel] = c
    if return_index:
        which[sel] = rows[i]
        return d, closest, which
    return d, closest


def ring_segments(n: int) -> np.ndarray:
    i = np.arange(n, dtype=np.int64)
    return np.stack([i, (i + 1) % n], 1)


def point_ring_distance(points, ring_points):
    """Unsigned distance from each point to a closed loop of ordered points."""
    R = np.asarray(ring_points, np.float64).reshape(-1, 3)
    return point_polyline_distance(points, R, ring_segments(len(R)))
