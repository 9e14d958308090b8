"""Exact level-set cuts of triangle surfaces (clip-array, Section 2.2).

Every triangle crossed by f = level is split along the straight segment where
the linear interpolant of f equals the level:

* original vertices are kept bit-exact;
* one new vertex per crossed edge, shared by both triangles of that edge, so
  the result is conforming; it is placed by linear interpolation and carries the
  exact value ``level``;
* point arrays are interpolated along the edge (integer arrays take the nearer
  end), tags and cell arrays are copied from the parent triangle;
* a vertex whose crossing parameter on some crossed edge is within ``snap``
  (relative to the edge, default 1e-3) of it is put onto the level in value (its
  position is kept), so no sliver narrower than ``snap`` × edge is created and no
  triangle falls below ``min_area`` × diagonal²; the cut then lies within
  ``snap`` × edge of the exact level (``snap=0``: exact up to the area guard);
  vertices exactly on the level are never duplicated;
* the quadrilateral left on one side of a cut triangle is split along the
  diagonal that gives the better minimum triangle quality.

Vectorised: no Python loop over triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .topology import edge_info as edge_info_sorted  # noqa: F401  (one sort-based implementation)
from .topology import unique_sorted  # noqa: F401

from ..mesh import Surface

DEFAULT_SNAP = 1e-3
#: no output triangle smaller than this × bounding-box diagonal² (100× below it counts as degenerate)
DEFAULT_MIN_AREA = 1e-10


@dataclass
class Cut:
    surface: Surface
    values: np.ndarray       # f on the output points (exactly ``level`` on the cut)
    side: np.ndarray         # -1 below, +1 above, per output triangle
    parent: np.ndarray       # input triangle of each output triangle
    on_level: np.ndarray     # bool per output point: lies on the level (new or snapped)


def used_vertices(tris: np.ndarray, n_points: int) -> np.ndarray:
    """Sorted ids of the vertices used by ``tris`` (a mask, no sort)."""
    m = np.zeros(n_points, bool)
    m[np.asarray(tris).ravel()] = True
    return np.flatnonzero(m)


def _quality(P0, P1, P2):
    """2*sqrt(3)*area / sum of squared edges (1 for equilateral)."""
    a = P1 - P0
    b = P2 - P0
    c = P2 - P1
    area2 = np.linalg.norm(np.cross(a, b), axis=-1)
    den = np.einsum("...i,...i->...", a, a) + np.einsum("...i,...i->...", b, b) + np.einsum("...i,...i->...", c, c)
    return np.divide(np.sqrt(3.0) * area2, den, out=np.zeros_like(area2), where=den > 0)


def cut_surface_full(s: Surface, values, level: float, snap: float = DEFAULT_SNAP,
                     region: np.ndarray | None = None, min_area: float = DEFAULT_MIN_AREA) -> Cut:
    """Split every triangle crossing f = ``level``; see the module docstring.

    ``region`` (bool per triangle) limits the cut to those triangles; a triangle
    outside it that shares a cut edge is split too (keeping its arrays and tags)
    so the result stays conforming, and is otherwise left alone."""
    f = np.asarray(values, np.float64).reshape(-1)
    if f.shape[0] != s.n_points:
        raise ValueError(f"values has {f.shape[0]} entries for {s.n_points} points")
    tris = np.asarray(s.triangles, np.int64)
    n, m = s.n_points, len(tris)
    g = f - float(level)
    sign = np.sign(g).astype(np.int8)
    reg = np.ones(m, bool) if region is None else np.asarray(region, bool)
    # only triangles with vertices on both sides can be cut: work on those
    S0 = sign[tris]
    C = np.flatnonzero((S0.min(1) < 0) & (S0.max(1) > 0))
    tc = tris[C]
    regc = reg[C]
    E = np.stack([tc[:, [0, 1]], tc[:, [1, 2]], tc[:, [2, 0]]], 1)     # (c, 3, 2): edge k = (k, k+1)
    # -- snapping: a crossing too close to an end moves that end onto the level;
    # "too close" is ``snap`` of the edge, or so close that the corner triangle
    # (area ~ t² × parent area) would be below ``min_area`` × diagonal²
    if len(C) and (snap > 0 or min_area > 0):
        er = E[regc]
        cr = sign[er[..., 0]] * sign[er[..., 1]] < 0
        if cr.any():
            e = er[cr]
            ga, gb = g[e[:, 0]], g[e[:, 1]]
            t = ga / (ga - gb)
            tol = np.full(len(e), float(snap))
            if min_area > 0:
                p = s.points[tc[regc]]
                area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
                area = np.repeat(area[:, None], 3, axis=1)[cr]
                lim = min_area * float(np.sum((s.points.max(0) - s.points.min(0)) ** 2)) if n else 0.0
                tol = np.maximum(tol, np.sqrt(np.divide(lim, area, out=np.full_like(area, 0.5), where=area > 0)))
            tol = np.minimum(tol, 0.49)
            sign[np.concatenate([e[t < tol, 0], e[t > 1.0 - tol, 1]])] = 0
    on_level_in = sign == 0
    # -- cut edges: edges of region triangles whose ends have opposite signs
    lo_all = np.minimum(E[..., 0], E[..., 1])
    hi_all = np.maximum(E[..., 0], E[..., 1])
    key_all = lo_all * n + hi_all                                            # (c, 3)
    crossing = sign[E[..., 0]] * sign[E[..., 1]] < 0
    ukey = unique_sorted(key_all[crossing & regc[:, None]])
    mc = len(C)
    if len(ukey):
        pos_k = np.clip(np.searchsorted(ukey, key_all), 0, len(ukey) - 1)
        cut = ukey[pos_k] == key_all
    else:
        pos_k = np.zeros((mc, 3), np.int64)
        cut = np.zeros((mc, 3), bool)
    ncut = cut.sum(1)
    two = ncut == 2
    one = ncut == 1
    # rotation: pattern A (two cut edges) puts their shared vertex first, pattern B
    # (one cut edge) the vertex opposite it
    uncut_idx = np.argmin(cut, axis=1)
    cut_idx = np.argmax(cut, axis=1)
    r = np.zeros(mc, np.int64)
    r[two] = (uncut_idx[two] + 2) % 3
    r[one] = (cut_idx[one] + 2) % 3
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    R = np.take_along_axis(tc, idx, axis=1)
    posr = np.take_along_axis(pos_k, idx, axis=1)   # edge k of R = (R_k, R_k+1)
    ulo, uhi = ukey // n, ukey % n
    glo, ghi = g[ulo], g[uhi]
    t = glo / (glo - ghi) if len(ukey) else np.zeros(0)                      # parameter from lo to hi
    P = s.points
    newP = P[ulo] + t[:, None] * (P[uhi] - P[ulo])
    allP = np.vstack([P, newP])
    Rt, Ro = R[two], R[one]
    v0, v1, v2 = Rt[:, 0], Rt[:, 1], Rt[:, 2]
    m01 = n + posr[two, 0]
    m02 = n + posr[two, 2]
    m12 = n + posr[one, 1]
    # quad (m01, v1, v2, m02): diagonal m01-v2 or v1-m02, whichever has the better min quality
    qa = np.minimum(_quality(allP[m01], allP[v1], allP[v2]), _quality(allP[m01], allP[v2], allP[m02]))
    qb = np.minimum(_quality(allP[m01], allP[v1], allP[m02]), _quality(allP[v1], allP[v2], allP[m02]))
    use_a = (qa >= qb)[:, None]
    quad1 = np.where(use_a, np.stack([m01, v1, v2], 1), np.stack([m01, v1, m02], 1))
    quad2 = np.where(use_a, np.stack([m01, v2, m02], 1), np.stack([v1, v2, m02], 1))
    keep = np.ones(m, bool)
    keep[C[two | one]] = False
    ids_keep, ids_two, ids_one = np.flatnonzero(keep), C[two], C[one]
    # output: the untouched triangles in input order, then the pieces of each cut
    # triangle (deterministic)
    pieces = np.concatenate([np.stack([v0, m01, m02], 1)[:, None], quad1[:, None], quad2[:, None]], 1).reshape(-1, 3)
    pieces_one = np.concatenate([np.stack([Ro[:, 0], Ro[:, 1], m12], 1)[:, None],
                                 np.stack([Ro[:, 0], m12, Ro[:, 2]], 1)[:, None]], 1).reshape(-1, 3)
    out_tris = np.concatenate([tris[keep], pieces, pieces_one]).astype(np.int64)
    parent = np.concatenate([ids_keep, np.repeat(ids_two, 3), np.repeat(ids_one, 2)]).astype(np.int64)
    new_sign = np.concatenate([sign, np.zeros(len(ukey), np.int8)])
    # all-zero triangles (on the level) count as below (f <= level)
    side = np.where(new_sign[out_tris].astype(np.int64).sum(1) > 0, 1, -1).astype(np.int8)
    # -- arrays
    point_data = {}
    for k, v in s.point_data.items():
        v = np.asarray(v)
        if v.shape[0] != n:
            continue
        if v.dtype.kind == "f":
            tt = t.reshape((-1,) + (1,) * (v.ndim - 1))
            nv = v[ulo] + tt * (v[uhi] - v[ulo])
        else:
            nv = np.where((t <= 0.5).reshape((-1,) + (1,) * (v.ndim - 1)), v[ulo], v[uhi])
        point_data[k] = np.concatenate([v, nv.astype(v.dtype)])
    cell_data = {k: np.asarray(v)[parent] for k, v in s.cell_data.items() if len(v) == m}
    tags = None if s.tags is None else s.tags[parent]
    new_values = np.concatenate([np.where(on_level_in, float(level), f), np.full(len(ukey), float(level))])
    out = Surface(allP, out_tris, tags, point_data, cell_data, dict(s.field_data), s.tags_source)
    on_level = np.concatenate([on_level_in, np.ones(len(ukey), bool)])
    return Cut(out, new_values, side, parent, on_level)


def cut_surface(s: Surface, values, level: float, snap: float = DEFAULT_SNAP, region=None):
    """Exact level-set split: ``(cut_surface, new_values, side)``.

    ``side`` is -1 for output triangles where f < level (or on it), +1 where f > level.
    """
    c = cut_surface_full(s, values, level, snap, region)
    return c.surface, c.values, c.side


def clip_surface(s: Surface, values, level: float, keep: str = "below", snap: float = DEFAULT_SNAP):
    """The part of the surface where f <= level (``keep='below'``) or f >= level
    (``'above'``), cut exactly on the level.  Returns ``(surface, values)``."""
    if keep not in ("below", "above"):
        raise ValueError("keep must be 'below' or 'above'")
    c = cut_surface_full(s, values, level, snap)
    mask = c.side < 0 if keep == "below" else c.side > 0
    part = c.surface.select_cells(mask, compact=True)
    used = part.field_data.pop("_original_point_ids")
    return part, c.values[used]


__all__ = ["Cut", "cut_surface", "cut_surface_full", "clip_surface", "DEFAULT_SNAP", "unique_sorted", "used_vertices",
           "edge_info_sorted"]
