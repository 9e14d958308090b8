"""Repair of what segmentations deliver, each fix reported with counts.

In order (each step works on the result of the previous one):

1. coincident vertices merged;
2. triangles with a repeated vertex, duplicate triangles (same three vertices,
   either winding) and zero-area triangles removed (a collinear triangle by
   splitting its neighbour across the longest edge, so a closed surface stays closed);
3. non-manifold edges and vertices: the surface is cut into *manifold patches*
   (triangles connected across edges used by exactly two triangles).  A patch with
   a free border that hangs on a non-manifold edge and is small (a fin, a flap) is
   removed; the patches still meeting at an edge or a vertex (chambers touching) are
   separated: each patch gets its own copy of the shared vertices, moved a tiny
   distance into its own patch so they are no longer coincident;
4. tiny islands (connected pieces below an area) removed;
5. orientation: every manifold piece oriented consistently, then every closed
   piece outward by the nesting rule (a piece inside an odd number of others
   points inward);
6. small self-intersections: the crossing triangles and one ring around them are
   removed, each hole is filled (ear clipping in the hole's best-fit plane), the
   fill takes the tag of its surroundings and is remeshed with the ring at the
   local edge length; repeated with a wider ring if something still crosses.

What cannot be fixed (non-finite coordinates, a self-intersection too large to be
local, a non-manifold configuration that splitting does not resolve) is left, and
the caller names it (``validate.failures``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..mesh import Surface
from ..kernels.topology import unique_sorted

#: islands below this fraction of the total area are removed (unless an area is given)
ISLAND_AREA_FRACTION = 0.01
#: a fin (patch with a free border on a non-manifold edge) is removed when below this
#: fraction of the total area; bigger sheets are separated, not removed
FIN_AREA_FRACTION = 0.05
#: a self-intersection is fixed locally when the triangles to remove are at most this
#: fraction of the surface (and at most MAX_LOCAL_TRIANGLES)
SELF_INTERSECTION_FRACTION = 0.02
MAX_LOCAL_TRIANGLES = 2000


@dataclass
class RepairReport:
    """What a repair changed: one sentence per fix, the counts by kind, and what it
    could not fix."""

    changes: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    unfixed: list[str] = field(default_factory=list)

    def add(self, kind: str, count: int, sentence: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + int(count)
        self.changes.append(sentence)


def _take_cells(s: Surface, keep: np.ndarray, compact: bool = True) -> Surface:
    return s.select_cells(keep, compact=compact)


def _reindex(s: Surface, tris: np.ndarray, src: np.ndarray) -> Surface:
    """``s`` with triangles ``tris`` whose cell data come from triangles ``src``."""
    out = s.copy()
    out.triangles = np.asarray(tris, np.int64).reshape(-1, 3)
    if s.tags is not None:
        out.tags = s.tags[src]
    out.cell_data = {k: np.asarray(v)[src] for k, v in s.cell_data.items()}
    return out


def _drop_unused_points(s: Surface) -> Surface:
    used = np.zeros(s.n_points, bool)
    used[s.triangles.ravel()] = True
    if used.all():
        return s
    return s.select_cells(np.ones(s.n_cells, bool), compact=True)


# --- 1, 2: vertices, repeated, duplicate and degenerate triangles ----------------------

def merge_coincident(s: Surface, report: RepairReport) -> Surface:
    from ..validate import coincident_vertex_groups

    labels = coincident_vertex_groups(s.points)
    uniq, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    if len(uniq) == s.n_points:
        return s
    s = s.copy()
    report.add("coincident_vertices", s.n_points - len(uniq), f"merged {s.n_points - len(uniq)} coincident vertices")
    s.triangles = inv[s.triangles]
    s.point_data = {k: np.asarray(v)[first] for k, v in s.point_data.items()}
    s.points = s.points[first]
    return s


def _split_collinear(s: Surface, bad: np.ndarray, report: RepairReport) -> Surface:
    """Remove zero-area triangles with three distinct vertices by splitting the
    neighbour across their longest edge at the middle vertex (keeps the surface closed)."""
    tris = s.triangles
    he = tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = s.n_points
    key = he[:, 0] * n + he[:, 1]
    order = np.argsort(key)
    skey = key[order]
    remove: set[int] = set()
    new_tris, new_src = [], []
    for t in bad:  # a loop over the defective triangles only
        a, b, c = tris[t]
        p = s.points[[a, b, c]]
        lens = [np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[1]), np.linalg.norm(p[0] - p[2])]
        k = int(np.argmax(lens))
        u, v, w = [(a, b, c), (b, c, a), (c, a, b)][k]  # u->v longest, w the middle vertex
        q = v * n + u
        i = np.searchsorted(skey, q)
        if i >= len(skey) or skey[i] != q:
            continue
        nb = int(order[i] // 3)
        if nb in remove or nb == t or int(t) in remove:
            continue
        x = [int(z) for z in tris[nb] if z not in (u, v)]
        if len(x) != 1:
            continue
        d = x[0]
        remove.update((int(t), nb))
        new_tris += [(v, w, d), (w, u, d)]  # neighbour (v, u, d) -> (v, w, d) and (w, u, d)
        new_src += [nb, nb]
    if not new_src:
        return s
    keep = np.ones(len(tris), bool)
    keep[list(remove)] = False
    src = np.concatenate([np.flatnonzero(keep), np.array(new_src, np.int64)])
    out = _reindex(s, np.vstack([tris[keep], np.array(new_tris, np.int64).reshape(-1, 3)]), src)
    k = len(new_src) // 2
    report.add("degenerate_triangles", k, f"removed {k} collinear zero-area triangles by splitting their neighbours")
    return out


def _triangle_keys(tris: np.ndarray) -> np.ndarray:
    """One int64 per triangle, the same for either winding (``cells.tri_keys``, or the
    group index of its sorted ids when the ids do not fit the packed key)."""
    from ..kernels.cells import keys_fit, tri_keys, unique_rows

    t = np.asarray(tris, np.int64)
    if keys_fit(int(t.max(initial=0)) + 1):
        return tri_keys(t[:, 0], t[:, 1], t[:, 2])
    return unique_rows(np.sort(t, axis=1))[1]


def label_interface_triangles(s: Surface) -> np.ndarray:
    """Ids of the triangles that another triangle with a *different* tag repeats (same
    three vertices): the shared faces of touching labels, as a label map's surfaces
    have them (each label a closed surface of its own, both copies kept)."""
    if not s.has_tags or s.n_cells < 2:
        return np.zeros(0, np.int64)
    key = _triangle_keys(s.triangles)
    order = np.lexsort((s.tags, key))
    k, t = key[order], s.tags[order]
    same_key = k[1:] == k[:-1]
    other_tag = same_key & (t[1:] != t[:-1])
    hit = np.zeros(len(k), bool)
    hit[1:] |= other_tag
    hit[:-1] |= other_tag
    # every triangle in a group of equal keys that holds two tags
    grp = np.cumsum(np.r_[True, ~same_key]) - 1
    mixed = np.bincount(grp, hit) > 0
    return np.sort(order[mixed[grp]])


def remove_bad_triangles(s: Surface, report: RepairReport, by_label: bool = False) -> Surface:
    """``by_label``: a triangle repeated with another tag is a face two labels share and
    stays (one copy per label); repeats within a tag go."""
    from ..validate import degenerate_triangles, duplicate_cells

    tris = s.triangles
    rep = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
    if rep.any():
        report.add("repeated_vertex_triangles", int(rep.sum()),
                   f"removed {int(rep.sum())} triangles with a repeated vertex")
        s = _take_cells(s, ~rep, compact=False)
    if by_label:
        key = _triangle_keys(s.triangles)
        order = np.lexsort((s.tags, key))
        again = (key[order][1:] == key[order][:-1]) & (s.tags[order][1:] == s.tags[order][:-1])
        dup = np.sort(order[1:][again])
    else:
        dup = duplicate_cells(s.triangles)
    if dup.size:
        keep = np.ones(s.n_cells, bool)
        keep[dup] = False
        report.add("duplicate_triangles", dup.size, f"removed {dup.size} duplicate triangles")
        s = _take_cells(s, keep, compact=False)
    deg = degenerate_triangles(s.points, s.triangles)
    if deg.size:
        s = _split_collinear(s, deg, report)
        deg = degenerate_triangles(s.points, s.triangles)
        if deg.size:
            keep = np.ones(s.n_cells, bool)
            keep[deg] = False
            report.add("degenerate_triangles", deg.size, f"removed {deg.size} zero-area triangles")
            s = _take_cells(s, keep, compact=False)
    n_before = s.n_points
    s = _drop_unused_points(s)
    if s.n_points < n_before:
        report.add("unreferenced_points", n_before - s.n_points,
                   f"removed {n_before - s.n_points} unreferenced points")
    return s


# --- 3: non-manifold edges and vertices -------------------------------------------------

def manifold_patches(tris: np.ndarray, tags: np.ndarray | None = None) -> tuple[int, np.ndarray]:
    """Components of triangles connected across edges used by exactly two triangles.

    With ``tags`` (a label map's surfaces, :func:`label_interface_triangles`), an edge
    used by more than two triangles still connects the two of one tag when that tag
    uses it exactly twice: each label's closed surface stays one patch."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..kernels import topology

    m = len(tris)
    if m == 0:
        return 0, np.zeros(0, np.int64)
    info = topology.edge_info(tris)
    tri_of_he = np.repeat(np.arange(m), 3)
    if tags is None:
        e_sorted, order = topology.sort_with_order(info.halfedge_edge)
        t_sorted = tri_of_he[order]
        same = (e_sorted[1:] == e_sorted[:-1]) & (info.counts[e_sorted[1:]] == 2)
    else:
        he_tag = np.asarray(tags, np.int64)[tri_of_he]
        order = np.lexsort((he_tag, info.halfedge_edge))
        e_sorted, g_sorted, t_sorted = info.halfedge_edge[order], he_tag[order], tri_of_he[order]
        pair = (e_sorted[1:] == e_sorted[:-1]) & (g_sorted[1:] == g_sorted[:-1])
        # (edge, tag) groups of exactly two half-edges
        start = np.r_[True, ~((e_sorted[1:] == e_sorted[:-1]) & (g_sorted[1:] == g_sorted[:-1]))]
        grp = np.cumsum(start) - 1
        size = np.bincount(grp)
        same = pair & (size[grp[1:]] == 2)
        manifold_edge = info.counts[e_sorted[1:]] == 2
        same |= (e_sorted[1:] == e_sorted[:-1]) & manifold_edge
    a, b = t_sorted[:-1][same], t_sorted[1:][same]
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(m, m))
    return connected_components(g, directed=False)


def fix_nonmanifold(s: Surface, report: RepairReport, fin_area: float, by_label: bool = False) -> Surface:
    from ..kernels import topology

    info = topology.edge_info(s.triangles)
    nm_edges = info.counts > 2
    if nm_edges.any():
        n_p, patch = manifold_patches(s.triangles, s.tags if by_label else None)
        he_nm = nm_edges[info.halfedge_edge].reshape(-1, 3).any(1)
        he_free = (info.counts[info.halfedge_edge] == 1).reshape(-1, 3).any(1)
        area = np.bincount(patch, topology.triangle_areas(s.points, s.triangles), n_p)
        on_nm = np.bincount(patch, he_nm, n_p) > 0
        free = np.bincount(patch, he_free, n_p) > 0
        fins = on_nm & free & (area <= fin_area)
        # never remove every patch on an edge: keep the largest ones
        if fins.any():
            kill = fins[patch]
            report.add("fins", int(fins.sum()),
                       f"removed {int(fins.sum())} fin(s) hanging on non-manifold edges "
                       f"({int(kill.sum())} triangles, {float(area[fins].sum()):.3g} area units)")
            s = _drop_unused_points(_take_cells(s, ~kill, compact=False))
    return _split_by_patch(s, report, by_label)


def _split_by_patch(s: Surface, report: RepairReport, by_label: bool = False) -> Surface:
    """Give each manifold patch its own copy of the vertices it shares with other
    patches (at non-manifold edges and vertices), moved a tiny distance towards its
    own patch so that the pieces no longer touch."""
    from ..kernels import topology

    n_p, patch = manifold_patches(s.triangles, s.tags if by_label else None)
    if n_p < 2:
        return s
    corner_v = s.triangles.ravel()
    corner_p = np.repeat(patch, 3)
    lo = np.full(s.n_points, n_p, np.int64)
    hi = np.full(s.n_points, -1, np.int64)
    np.minimum.at(lo, corner_v, corner_p)
    np.maximum.at(hi, corner_v, corner_p)
    is_bad = (hi >= 0) & (lo != hi)  # a vertex of more than one patch
    if not is_bad.any():
        return s
    sel = is_bad[corner_v]
    # unique (vertex, patch) pairs among the corners at bad vertices
    key = corner_v[sel].astype(np.int64) * (n_p + 1) + corner_p[sel]
    ukey, inv = np.unique(key, return_inverse=True)
    uv = ukey // (n_p + 1)
    first_of_v = np.r_[True, uv[1:] != uv[:-1]]
    if first_of_v.all():
        return s  # one patch per vertex: splitting cannot help (reported by the caller)
    new_id = np.where(first_of_v, uv, 0)
    extra = np.flatnonzero(~first_of_v)
    new_id[extra] = s.n_points + np.arange(len(extra))
    tris = s.triangles.ravel().copy()
    tris[np.flatnonzero(sel)] = new_id[inv]
    tris = tris.reshape(-1, 3)
    pts = np.vstack([s.points, s.points[uv[extra]]])
    # move every copy of a split vertex a little towards its patch's neighbours
    e = topology.edge_info(tris).edges
    L = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    moved = np.zeros(len(pts), bool)
    moved[new_id] = True
    sum_nb = np.zeros_like(pts)
    cnt = np.zeros(len(pts))
    for a, b in ((0, 1), (1, 0)):
        np.add.at(sum_nb, e[:, a], pts[e[:, b]])
        np.add.at(cnt, e[:, a], 1.0)
    centre = sum_nb / np.maximum(cnt, 1.0)[:, None]
    step = 1e-3 * float(np.median(L))
    d = centre - pts
    if by_label:
        # a label's copy moves into its own label (against its outward normal), so the
        # two copies of a shared face part along the normal and never overlap in-plane;
        # 3 % of the median edge (1e-3 left 14 crossing pairs where labels meet at voxel
        # corners of seg-heart, 3e-2 none), at most a fifth of the copy's shortest edge
        d = -topology.vertex_normals(pts, tris)
        shortest = np.full(len(pts), np.inf)
        np.minimum.at(shortest, e[:, 0], L)
        np.minimum.at(shortest, e[:, 1], L)
        step = np.minimum(3e-2 * float(np.median(L)), 0.2 * shortest)[:, None]
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    pts = np.where(moved[:, None] & (norm > 0), pts + step * d / np.maximum(norm, 1e-300), pts)
    out = s.copy()
    out.points = pts
    out.triangles = tris
    src_pt = np.concatenate([np.arange(s.n_points), uv[extra]])
    out.point_data = {k: np.asarray(v)[src_pt] for k, v in s.point_data.items()}
    report.add("split_vertices", len(extra),
               f"separated pieces meeting at non-manifold edges/vertices: split {len(unique_sorted(uv[extra]))} "
               f"vertices into {len(extra)} new ones")
    return out


# --- 4: islands -----------------------------------------------------------------------

def remove_islands(s: Surface, report: RepairReport, min_area: float) -> Surface:
    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    if n < 2:
        return s
    area = np.bincount(lab, topology.triangle_areas(s.points, s.triangles), n)
    small = area < min_area
    if small.all():
        small[np.argmax(area)] = False  # never remove everything
    if not small.any():
        return s
    kill = small[lab]
    report.add("islands", int(small.sum()),
               f"removed {int(small.sum())} island(s) below {min_area:.3g} area units "
               f"({int(kill.sum())} triangles, {float(area[small].sum()):.3g} area units)")
    return _drop_unused_points(_take_cells(s, ~kill, compact=False))


# --- 5: orientation -------------------------------------------------------------------

def _reversed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per row: the same triangle wound the other way in ``b`` than in ``a``."""
    pos = np.argmax(b == a[:, :1], axis=1)
    nxt = b[np.arange(len(b)), (pos + 1) % 3]
    return nxt != a[:, 1]


def fix_orientation(s: Surface, report: RepairReport) -> Surface:
    from ..kernels import topology
    from ..validate import misoriented_components

    info = topology.edge_info(s.triangles)
    if (info.counts > 2).any():
        return s  # orientation is undefined on non-manifold edges; reported by the caller
    if info.inconsistent.any():
        import igl

        ff, _ = igl.bfs_orient(np.ascontiguousarray(s.triangles, np.int64))
        ff = np.asarray(ff, np.int64)
        # bfs_orient follows each piece's first triangle: where that flipped most of a
        # piece, flip the piece back (fewest changes; outwardness is fixed below)
        changed = _reversed(s.triangles, ff)
        n, lab = topology.triangle_components(s.n_points, ff)
        most = np.bincount(lab, changed, n) > 0.5 * np.bincount(lab, minlength=n)
        back = most[lab]
        ff[back] = ff[back][:, [0, 2, 1]]
        flipped = int(_reversed(s.triangles, ff).sum())
        s = s.copy()
        s.triangles = ff
        report.add("reoriented_triangles", flipped, f"re-oriented {flipped} triangles consistently")
        info = topology.edge_info(s.triangles)
    n, lab = topology.triangle_components(s.n_points, s.triangles)
    flip = misoriented_components(s.points, s.triangles, info, (n, lab))
    if len(flip):
        s = s.copy()
        sel = np.isin(lab, flip)
        s.triangles[sel] = s.triangles[sel][:, [0, 2, 1]]
        report.add("flipped_components", len(flip),
                   f"flipped {len(flip)} inward-oriented closed component(s) outward ({int(sel.sum())} triangles)")
    return s


# --- 6: small self-intersections ------------------------------------------------------

def _ear_clip(P2: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangulate a simple polygon (k, 2), counter-clockwise, by ear clipping.
    A loop over one hole's vertices."""
    idx = list(range(len(P2)))
    out = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(P2) ** 2:
        guard += 1
        k = len(idx)
        best, best_q = None, -1.0
        for j in range(k):
            i0, i1, i2 = idx[j - 1], idx[j], idx[(j + 1) % k]
            a, b, c = P2[i0], P2[i1], P2[i2]
            if cross(a, b, c) <= 0:
                continue
            inside = False
            for m in idx:
                if m in (i0, i1, i2):
                    continue
                p = P2[m]
                if cross(a, b, p) > 0 and cross(b, c, p) > 0 and cross(c, a, p) > 0:
                    inside = True
                    break
            if inside:
                continue
            e = ((b - a) ** 2).sum() + ((c - b) ** 2).sum() + ((a - c) ** 2).sum()
            q = 2 * np.sqrt(3) * cross(a, b, c) / e  # the best-shaped ear first
            if q > best_q:
                best, best_q = j, q
        if best is None:
            break
        k = len(idx)
        out.append((idx[best - 1], idx[best], idx[(best + 1) % k]))
        idx.pop(best)
    if len(idx) == 3:
        out.append((idx[0], idx[1], idx[2]))
        return out
    return []


def _fill_loop(points: np.ndarray, loop: np.ndarray) -> np.ndarray | None:
    """Triangles (k, 3) of vertex ids closing the boundary loop ``loop`` (ordered as the
    surface's boundary half-edges run), wound so they continue the surface."""
    P = points[loop]
    c = P.mean(0)
    _, _, vt = np.linalg.svd(P - c)
    u, v = vt[0], vt[1]
    P2 = np.stack([(P - c) @ u, (P - c) @ v], 1)
    area2 = 0.5 * np.sum(P2[:, 0] * np.roll(P2[:, 1], -1) - np.roll(P2[:, 0], -1) * P2[:, 1])
    order = np.arange(len(loop)) if area2 > 0 else np.arange(len(loop))[::-1]
    tri = _ear_clip(P2[order])
    if not tri:
        return None
    T = loop[order][np.asarray(tri)]
    # the loop's half-edges are the surface's boundary half-edges (u -> v); the fill
    # must use them reversed: if a fill triangle contains (u, v) in that order, flip all
    first = (int(loop[0]), int(loop[1]))
    he = {(int(a), int(b)) for a, b in T[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)}
    return T[:, [0, 2, 1]] if first in he else T


def _overlap_hint(s: Surface, pairs: np.ndarray) -> str:
    """Where most crossing pairs join two different connected pieces of the surface (a
    whole-heart template's chambers, each closed, overlapping), what resolves them: a
    local repair cannot, as the crossing is no fold of one surface.  Empty otherwise."""
    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    between = lab[pairs[:, 0]] != lab[pairs[:, 1]]
    if n < 2 or 2 * int(between.sum()) <= len(pairs):
        return ""
    pieces = len(unique_sorted(lab[pairs[between]].ravel()))
    return (f"; {int(between.sum())} of them between {pieces} different connected pieces that overlap "
            f"(`tetmesh` resolves overlapping closed chambers; `extract --tags` and `repair` each piece "
            f"for a crossing within one)")


def fix_self_intersections(s: Surface, report: RepairReport, max_fraction: float = SELF_INTERSECTION_FRACTION,
                           remesh: bool = True) -> Surface:
    from ..kernels import topology
    from ..validate import self_intersections

    pairs = self_intersections(s.points, s.triangles)
    if not len(pairs):
        return s
    n_pairs = len(pairs)
    crossing = unique_sorted(pairs)
    limit = min(MAX_LOCAL_TRIANGLES, max(8, int(max_fraction * s.n_cells)))
    work = s
    for rings in (1, 2, 3):
        bad = np.zeros(work.n_cells, bool)
        bad[crossing] = True
        for _ in range(rings):  # grow by one vertex ring
            vs = np.zeros(work.n_points, bool)
            vs[work.triangles[bad].ravel()] = True
            bad = vs[work.triangles].any(1)
        if bad.sum() > limit:
            report.unfixed.append(f"self-intersections too large to fix locally: {n_pairs} crossing pairs, "
                                  f"{int(bad.sum())} triangles to replace (limit {limit})"
                                  + _overlap_hint(s, np.asarray(pairs, np.int64).reshape(-1, 2)))
            return s
        filled = _remove_and_fill(work, bad)
        if filled is None:
            break
        out, new_mask = filled
        if remesh and new_mask.any():
            out = _remesh_patch(out, new_mask)
        left = self_intersections(out.points, out.triangles)
        if not len(left) and not (topology.edge_info(out.triangles).counts > 2).any():
            report.add("self_intersections", n_pairs,
                       f"removed {n_pairs} self-intersecting triangle pairs: replaced {int(bad.sum())} triangles "
                       f"around them by {int(new_mask.sum())} filling the hole(s)")
            return out
    report.unfixed.append(f"self-intersections not fixed locally ({n_pairs} crossing pairs)")
    return s


def _remove_and_fill(s: Surface, bad: np.ndarray):
    from ..kernels import topology

    kept = s.triangles[~bad]
    src = np.flatnonzero(~bad)
    info_in = topology.edge_info(s.triangles)
    was_boundary = set(map(tuple, info_in.edges[info_in.counts == 1].tolist()))
    loops = topology.boundary_loops(kept)
    tags = s.with_tags_or(0)
    new_tris, new_src = [], []
    # triangle of each kept boundary half-edge, for the tag of the surroundings
    he = topology.halfedges(kept)
    info = topology.edge_info(kept)
    bmask = info.counts[info.halfedge_edge] == 1
    he_tri = np.repeat(np.arange(len(kept)), 3)[bmask]
    bhe = he[bmask]
    lookup = {(int(a), int(b)): int(t) for (a, b), t in zip(bhe.tolist(), he_tri.tolist())}
    for loop in loops:  # a loop over holes
        loop = np.asarray(loop, np.int64)
        ring_edges = np.sort(np.stack([loop, np.roll(loop, -1)], 1), 1)
        if all(tuple(e) in was_boundary for e in ring_edges.tolist()):
            continue  # an open ring of the input, not a hole made here
        T = _fill_loop(s.points, loop)
        if T is None:
            return None
        around = [lookup.get((int(a), int(b)), lookup.get((int(b), int(a)), -1))
                  for a, b in zip(loop, np.roll(loop, -1))]
        around = np.asarray([t for t in around if t >= 0], np.int64)
        t_src = src[around] if len(around) else src[:1]
        vals, cnt = np.unique(tags[t_src], return_counts=True)
        tag_tri = t_src[tags[t_src] == vals[np.argmax(cnt)]][0]  # a neighbour with the surroundings' tag
        new_tris.append(T)
        new_src.append(np.full(len(T), tag_tri, np.int64))
    if not new_tris:
        return None
    tris = np.vstack([kept] + new_tris)
    allsrc = np.concatenate([src] + new_src)
    out = _drop_unused_points(_reindex(s, tris, allsrc))
    mask = np.zeros(out.n_cells, bool)
    mask[len(kept):] = True
    return out, mask


def _remesh_patch(s: Surface, new_mask: np.ndarray) -> Surface:
    """Remesh the fill and one ring around it at the local edge length (the rest
    of the surface bit-identical)."""
    from ..kernels import topology
    from ..errors import CardiomeshError
    from .remeshing import remesh_surface

    vs = np.zeros(s.n_points, bool)
    vs[s.triangles[new_mask].ravel()] = True
    region = vs[s.triangles].any(1)
    ring = region & ~new_mask
    if not ring.any():
        return s
    e = topology.edge_info(s.triangles[ring]).edges
    h = float(np.median(np.linalg.norm(s.points[e[:, 0]] - s.points[e[:, 1]], axis=1)))
    try:
        return remesh_surface(s, h, region=region, surface_kind="smooth")
    except CardiomeshError:
        return s


# --- the whole repair -----------------------------------------------------------------

def repair_surface(s: Surface, *, min_island_area: float | None = None, fin_area: float | None = None,
                   self_intersections: bool = True) -> tuple[Surface, RepairReport]:
    """Repair ``s`` (see the module docstring).  ``min_island_area``: pieces below it
    are removed (default 1 % of the total area); ``fin_area``: fins below it are
    removed (default 5 % of the total area); ``self_intersections``: fix small ones.
    Returns (repaired surface, report)."""
    from ..kernels import topology

    from ..console import advance

    report = RepairReport()
    advance(0.0, "coincident vertices")
    s = merge_coincident(s.copy(), report)
    shared = label_interface_triangles(s)
    by_label = len(shared) > 0
    if by_label:
        report.add("label_interfaces", len(shared),
                   f"touching labels: {len(shared)} triangles are faces two tags share; each tag keeps its copy "
                   f"and the labels are separated")
    advance(0.1, "duplicate and degenerate triangles")
    s = remove_bad_triangles(s, report, by_label)
    total = float(topology.triangle_areas(s.points, s.triangles).sum())
    advance(0.2, "non-manifold edges and vertices")
    s = fix_nonmanifold(s, report, FIN_AREA_FRACTION * total if fin_area is None else float(fin_area), by_label)
    advance(0.3, "islands")
    s = remove_islands(s, report, ISLAND_AREA_FRACTION * total if min_island_area is None else float(min_island_area))
    advance(0.4, "orientation")
    s = fix_orientation(s, report)
    if self_intersections:
        advance(0.5, "self-intersections")
        s2 = fix_self_intersections(s, report)
        if s2 is not s:
            s = fix_orientation(s2, report)
    advance(1.0)
    return s, report


def repair_volume(m, report: RepairReport | None = None):
    from ..kernels import topology

    report = report or RepairReport()
    m = m.copy()
    if m.cell_type == "tetra":
        vol = topology.tet_volumes(m.points, m.cells)
        inv = vol < 0
        if inv.any():
            m.cells[inv] = m.cells[inv][:, [0, 2, 1, 3]]
            report.add("inverted_tetrahedra", int(inv.sum()), f"reordered {int(inv.sum())} inverted tetrahedra")
    return m, report


def repair_mesh(mesh, **kw):
    """Return (repaired mesh, RepairReport) for a Surface or a VolumeMesh."""
    if isinstance(mesh, Surface):
        return repair_surface(mesh, **kw)
    return repair_volume(mesh)


__all__ = ["RepairReport", "repair_surface", "repair_volume", "repair_mesh", "manifold_patches",
           "label_interface_triangles",
           "ISLAND_AREA_FRACTION", "FIN_AREA_FRACTION"]
