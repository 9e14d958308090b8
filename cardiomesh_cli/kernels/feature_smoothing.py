"""Taubin smoothing that keeps a tagged surface's features: tag borders are smoothed
only along themselves (as curves), their junctions and open boundary rings stay put.

Used before remeshing a segmentation-like (voxel staircase) surface: the steps and
the zig-zag of tag borders that follow voxel faces are what MMG would otherwise keep
as features (every turn of a jagged border becomes a corner MMG never removes)."""

from __future__ import annotations

import numpy as np

#: Taubin weights (shrink, then inflate), as the segmentation samples use
TAUBIN = (0.5, -0.53)


def _mean_operator(n: int, edges: np.ndarray):
    import scipy.sparse as sp

    if len(edges) == 0:
        return sp.csr_matrix((n, n)), np.zeros(n)
    a = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                      shape=(n, n)).tocsr()
    deg = np.asarray(a.sum(1)).reshape(-1)
    return sp.diags(1.0 / np.maximum(deg, 1.0)) @ a, deg


def feature_classes(n_points: int, triangles: np.ndarray, tags: np.ndarray, feature_edges: np.ndarray | None = None):
    """Per point: 0 inside a tag, 1 on a tag border or feature curve (two such edges), 2 fixed
    (a junction of borders, the end of a border, an open boundary ring or a
    non-manifold edge).  Also the border edges (k, 2)."""
    from . import topology

    info = topology.edge_info(triangles)
    e = info.edges
    pos = info.halfedge_edge
    t_of = np.repeat(np.arange(len(triangles)), 3)
    g = np.asarray(tags)[t_of]
    lo = np.full(len(e), np.iinfo(np.int64).max)
    hi = np.full(len(e), np.iinfo(np.int64).min)
    np.minimum.at(lo, pos, g)
    np.maximum.at(hi, pos, g)
    border = (lo != hi) & (info.counts == 2)
    if feature_edges is not None and len(feature_edges):
        fe = np.sort(np.asarray(feature_edges, np.int64).reshape(-1, 2), 1)
        key = e[:, 0] * n_points + e[:, 1]
        border |= np.isin(key, fe[:, 0] * n_points + fe[:, 1]) & (info.counts == 2)
    cls = np.zeros(n_points, np.int8)
    bdeg = np.bincount(e[border].ravel(), minlength=n_points)
    cls[bdeg > 0] = 1
    cls[(bdeg > 0) & (bdeg != 2)] = 2
    # a border vertex touching three tags is a junction even with two border edges
    pt = np.unique(np.c_[triangles.ravel(), np.repeat(np.asarray(tags, np.int64), 3)], axis=0)
    ntags = np.bincount(pt[:, 0], minlength=n_points)
    cls[ntags >= 3] = 2
    cls[e[info.counts != 2].ravel()] = 2
    return cls, e[border], e


def smooth_keeping_features(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, passes: int,
                            fixed: np.ndarray | None = None, feature_edges: np.ndarray | None = None) -> np.ndarray:
    """``passes`` Taubin passes: points inside a tag move to the mean of their
    neighbours, points on a tag border to the mean of their two border neighbours
    (a border curve in a plane stays in it), junctions, open rings and ``fixed``
    (a boolean per point) not at all.  ``feature_edges`` (k, 2): creases inside the
    tags, smoothed along themselves as the borders are.  Returns the new points."""
    n = len(points)
    if passes <= 0 or len(triangles) == 0:
        return np.array(points, np.float64, copy=True)
    cls, border, edges = feature_classes(n, triangles, tags, feature_edges)
    if fixed is not None:
        cls = np.where(np.asarray(fixed, bool), 2, cls)
    w_all, _ = _mean_operator(n, edges)
    w_border, _ = _mean_operator(n, border)
    inner = (cls == 0)[:, None].astype(np.float64)
    on_border = (cls == 1)[:, None].astype(np.float64)
    tris = np.asarray(triangles, np.int64)
    p = np.array(points, np.float64, copy=True)
    n0 = _normals(p, tris)
    pairs = _neighbour_pairs(tris)
    for _ in range(int(passes)):
        p = _guarded_pass(p, tris, n0, pairs, inner, on_border, w_all, w_border)
    return p


def _normals(p: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Unnormalised triangle normals (the cross product written out: np.cross is slow)."""
    a = p[tris[:, 0]]
    u = p[tris[:, 1]] - a
    v = p[tris[:, 2]] - a
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1], u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], 1)


def _neighbour_pairs(tris: np.ndarray) -> np.ndarray:
    """(k, 2) the two triangles of each manifold edge."""
    from . import topology

    info = topology.edge_info(tris)
    order = np.argsort(info.halfedge_edge, kind="stable")
    start = np.r_[0, np.cumsum(info.counts)[:-1]]
    two = info.counts == 2
    return np.stack([order[start[two]] // 3, order[start[two] + 1] // 3], 1)


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _guarded_pass(p, tris, n0, pairs, inner, on_border, w_all, w_border, rounds: int = 6) -> np.ndarray:
    """One Taubin pass (shrink, then inflate), except for the corners of triangles it
    would turn by more than 60° (or against their input normal ``n0``) or shrink to a
    tenth of their area, or that it would fold against a neighbour (more than 100°
    between their normals, and more than before): a border pulled straight across
    the fan beside it folds it.
    Those points sit the pass out (both half-steps, so that Taubin's balance holds),
    as many rounds as it takes (a few); if folds remain, the pass is skipped."""
    before = _normals(p, tris)
    a_before = _norm(before)
    ub = before / np.maximum(a_before, 1e-300)[:, None]
    cos_before = np.einsum("ij,ij->i", ub[pairs[:, 0]], ub[pairs[:, 1]])
    cos_limit = np.minimum(cos_before, np.cos(np.radians(100.0)))
    move = np.ones((len(p), 1))
    for _ in range(rounds):
        q = p
        for f in TAUBIN:
            q = q + f * move * (inner * (w_all @ q - q) + on_border * (w_border @ q - q))
        after = _normals(q, tris)
        a1 = _norm(after)
        ua = after / np.maximum(a1, 1e-300)[:, None]
        bad = ((np.einsum("ij,ij->i", ub, ua) < 0.5) | (a1 < 0.1 * a_before) | (np.einsum("ij,ij->i", n0, ua) < 0.0))
        fold = np.einsum("ij,ij->i", ua[pairs[:, 0]], ua[pairs[:, 1]]) < cos_limit
        bad[pairs[fold].ravel()] = True
        if not bad.any():
            return q
        move[tris[bad].ravel()] = 0.0
    return p


__all__ = ["smooth_keeping_features", "feature_classes", "TAUBIN"]
