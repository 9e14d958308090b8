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
  (relative to the edge) of it is moved onto the level in value (its position
  is kept), so no sliver narrower than ``snap`` × edge is created; vertices
  exactly on the level are never duplicated;
* the quadrilateral left on one side of a cut triangle is split along the
  diagonal that gives the better minimum triangle quality.

Vectorised: no Python loop over triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import Surface

DEFAULT_SNAP = 1e-6


@dataclass
class Cut:
    surface: Surface
    values: np.ndarray       # f on the output points (exactly ``level`` on the cut)
    side: np.ndarray         # -1 below, +1 above, per output triangle
    parent: np.ndarray       # input triangle of each output triangle
    on_level: np.ndarray     # bool per output point: lies on the level (new or snapped)


def _quality(P0, P1, P2):
    """2*sqrt(3)*area / sum of squared edges (1 for equilateral)."""
    a = P1 - P0
    b = P2 - P0
    c = P2 - P1
    area2 = np.linalg.norm(np.cross(a, b), axis=-1)
    den = np.einsum("...i,...i->...", a, a) + np.einsum("...i,...i->...", b, b) + np.einsum("...i,...i->...", c, c)
    return np.divide(np.sqrt(3.0) * area2, den, out=np.zeros_like(area2), where=den > 0)


def cut_surface_full(s: Surface, values, level: float, snap: float = DEFAULT_SNAP) -> Cut:
    """Split every triangle crossing f = ``level``; see the module docstring."""
    f = np.asarray(values, np.float64).reshape(-1)
    if f.shape[0] != s.n_points:
        raise ValueError(f"values has {f.shape[0]} entries for {s.n_points} points")
    tris = np.asarray(s.triangles, np.int64)
    n, m = s.n_points, len(tris)
    g = f - float(level)
    sign = np.sign(g).astype(np.int8)
    # -- snapping: a crossing too close to an end moves that end onto the level
    if snap > 0 and m:
        e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
        cross = sign[e[:, 0]] * sign[e[:, 1]] < 0
        e = e[cross]
        if len(e):
            ga, gb = g[e[:, 0]], g[e[:, 1]]
            t = ga / (ga - gb)
            snap_v = np.concatenate([e[t < snap, 0], e[t > 1.0 - snap, 1]])
            sign[snap_v] = 0
    on_level_in = sign == 0
    s0, s1, s2 = sign[tris[:, 0]], sign[tris[:, 1]], sign[tris[:, 2]]
    S = np.stack([s0, s1, s2], 1)
    nz = (S != 0).sum(1)
    pos = (S > 0).sum(1)
    neg = (S < 0).sum(1)
    two = (pos > 0) & (neg > 0) & (nz == 3)        # two crossed edges
    one = (pos == 1) & (neg == 1) & (nz == 2)      # one crossed edge through a vertex on the level
    keep = ~(two | one)
    # -- rotation so that the special vertex is first
    Sr1 = np.roll(S, -1, axis=1)
    Sr2 = np.roll(S, -2, axis=1)
    isolated = (S != Sr1) & (S != Sr2)             # for 'two': the lone-sign vertex
    zero = S == 0                                  # for 'one': the vertex on the level
    r = np.zeros(m, np.int64)
    r[two] = np.argmax(isolated[two], axis=1)
    r[one] = np.argmax(zero[one], axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    R = np.take_along_axis(tris, idx, axis=1)
    # -- crossed edges, one new vertex each (canonical lo<hi for conformity)
    e_two_a = R[two][:, [0, 0]].ravel()
    e_two_b = R[two][:, [1, 2]].ravel()
    e_one_a = R[one][:, 1]
    e_one_b = R[one][:, 2]
    ea = np.concatenate([e_two_a, e_one_a])
    eb = np.concatenate([e_two_b, e_one_b])
    lo, hi = np.minimum(ea, eb), np.maximum(ea, eb)
    key = lo * n + hi
    ukey, inv = np.unique(key, return_inverse=True)
    ulo, uhi = ukey // n, ukey % n
    glo, ghi = g[ulo], g[uhi]
    t = glo / (glo - ghi)                          # parameter from lo to hi
    P = s.points
    newP = P[ulo] + t[:, None] * (P[uhi] - P[ulo])
    new_ids = n + inv
    n_two = int(two.sum())
    m01 = new_ids[: 2 * n_two:2]
    m02 = new_ids[1: 2 * n_two:2]
    m12 = new_ids[2 * n_two:]
    allP = np.vstack([P, newP])
    # -- triangles
    Rt = R[two]
    Ro = R[one]
    v0, v1, v2 = Rt[:, 0], Rt[:, 1], Rt[:, 2]
    # quad (m01, v1, v2, m02): diagonal m01-v2 or v1-m02, whichever has the better min quality
    qa = np.minimum(_quality(allP[m01], allP[v1], allP[v2]), _quality(allP[m01], allP[v2], allP[m02]))
    qb = np.minimum(_quality(allP[m01], allP[v1], allP[m02]), _quality(allP[v1], allP[v2], allP[m02]))
    use_a = qa >= qb
    quad1 = np.where(use_a[:, None], np.stack([m01, v1, v2], 1), np.stack([m01, v1, m02], 1))
    quad2 = np.where(use_a[:, None], np.stack([m01, v2, m02], 1), np.stack([v1, v2, m02], 1))
    iso_side = np.take_along_axis(S[two], r[two][:, None], axis=1)[:, 0].astype(np.int8)
    kept_side = np.where(pos[keep] > 0, 1, -1).astype(np.int8)   # all-zero triangles count as below (f <= level)
    ro = r[one]
    s1o = np.take_along_axis(S[one], ((ro + 1) % 3)[:, None], axis=1)[:, 0].astype(np.int8)
    tri_parts = [tris[keep], np.stack([v0, m01, m02], 1), quad1, quad2,
                 np.stack([Ro[:, 0], Ro[:, 1], m12], 1), np.stack([Ro[:, 0], m12, Ro[:, 2]], 1)]
    side_parts = [kept_side, iso_side, -iso_side, -iso_side, s1o, -s1o]
    ids_keep, ids_two, ids_one = np.flatnonzero(keep), np.flatnonzero(two), np.flatnonzero(one)
    parent_parts = [ids_keep, ids_two, ids_two, ids_two, ids_one, ids_one]
    out_tris = np.concatenate(tri_parts).astype(np.int64)
    side = np.concatenate(side_parts).astype(np.int8)
    parent = np.concatenate(parent_parts).astype(np.int64)
    # deterministic order: by parent, then by part
    order = np.argsort(parent, kind="stable")
    out_tris, side, parent = out_tris[order], side[order], parent[order]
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


def cut_surface(s: Surface, values, level: float, snap: float = DEFAULT_SNAP):
    """Exact level-set split: ``(cut_surface, new_values, side)``.

    ``side`` is -1 for output triangles where f < level (or on it), +1 where f > level.
    """
    c = cut_surface_full(s, values, level, snap)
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


__all__ = ["Cut", "cut_surface", "cut_surface_full", "clip_surface", "DEFAULT_SNAP"]
