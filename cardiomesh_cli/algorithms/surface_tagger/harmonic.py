"""The surface tagger's harmonic-array (Section 2.2, steps 1–9): move the vertices
of the zig-zag ring onto the exact level curve, extend the motion harmonically over a
buffer of radius ρ, update f, re-tag; same points and triangles as the input."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable
import numpy as np
from ...kernels import topology
from ...errors import InputError, OutputRefused
from ...kernels.levelset import edge_info_sorted, used_vertices
from ...mesh import Surface
from .arrays import (DEFAULT_INSIDE_TAG, active_cells, base_tags, cell_values, chain_edges, check_array, check_level,
                     inside_cells, tag_border_edges)


# --------------------------------------------------------------------------- harmonic-array

@dataclass
class HarmonicInfo:
    moved_points: int = 0
    ring_points: int = 0
    freed_points: int = 0
    buffer_points: int = 0
    radius: float = 0.0
    max_displacement: float = 0.0
    min_quality_in: float = 0.0
    min_quality_out: float = 0.0
    max_level_error: float = 0.0
    disagreements: int = 0
    extra: dict = field(default_factory=dict)


def _harmonic_solve(points, tris, fixed_ids, fixed_values):
    """Dirichlet problem Δφ = 0 on the (sub)surface, natural conditions elsewhere
    (the shared robust Laplace–Beltrami kernel: one factorisation, d solves)."""
    from ...kernels.laplace import LaplaceBeltrami

    return np.asarray(LaplaceBeltrami(points, tris, robust=True).solve(fixed_ids, fixed_values), np.float64)




def level_curve(s: Surface, f: np.ndarray, sigma: float, active: np.ndarray | None = None,
                return_vertex: bool = False):
    """Γ_CLIP = {f = σ} as segments: ``(points (k,3), segments (j,2))`` (step 1);
    with ``return_vertex`` also a vertex of the triangle holding each segment."""
    f = np.asarray(f, np.float64)
    tris = s.triangles if active is None else s.triangles[active]
    g = f - sigma
    sg = np.sign(g)
    gt = g[tris]
    tris = tris[(gt.min(1) <= 0) & (gt.max(1) >= 0)]     # only triangles touching the level
    # per triangle, points where the linear interpolant crosses the level on each edge
    E = np.stack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], 1)
    ga, gb = g[E[..., 0]], g[E[..., 1]]
    cross = (sg[E[..., 0]] * sg[E[..., 1]] < 0)
    on_a = sg[E[..., 0]] == 0
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cross, ga / (ga - gb), 0.0)
    P = s.points
    pts = P[E[..., 0]] + t[..., None] * (P[E[..., 1]] - P[E[..., 0]])
    hit = cross | on_a
    nh = hit.sum(1)
    two = nh == 2
    if not two.any():
        empty = (np.zeros((0, 3)), np.zeros((0, 2), np.int64))
        return empty + (np.zeros(0, np.int64),) if return_vertex else empty
    idx = np.argsort(~hit[two], axis=1, kind="stable")[:, :2]
    seg_pts = np.take_along_axis(pts[two], idx[..., None], axis=1)   # (j, 2, 3)
    # edges lying on the level (both ends zero) also belong to the curve
    both = (sg[E[..., 0]] == 0) & (sg[E[..., 1]] == 0)
    extra = np.stack([P[E[..., 0][both]], P[E[..., 1][both]]], 1) if both.any() else np.zeros((0, 2, 3))
    allseg = np.concatenate([seg_pts, extra])
    pts_out = allseg.reshape(-1, 3)
    segs = np.arange(len(pts_out)).reshape(-1, 2)
    if return_vertex:
        return pts_out, segs, np.concatenate([tris[two][:, 0], E[..., 0][both]])
    return pts_out, segs


def _triangle_lookup(tris: np.ndarray, n: int):
    st = np.sort(tris, axis=1)
    key = (st[:, 0] * n + st[:, 1]) * n + st[:, 2]
    order = np.argsort(key)
    return key[order], order


def fixing_point_correction(loop: np.ndarray, closed: bool, tri_keys, tri_order, n: int) -> tuple[list[int], list[int]]:
    """Step 3: where three consecutive ring points x_i, x_{i+1}, x_{i+2} are the
    vertices of one triangle c, delete one of them from Γ_Δ so c cannot collapse.
    The deleted point is x_{i+1}: the ring then takes c's third edge x_i–x_{i+2}
    (c changes side) and x_{i+1} becomes a free point of the buffer.  A triple
    touching a point already deleted in this pass is left for the next pass (the
    paper's rule of never deleting two neighbours).  Returns (deleted vertex ids,
    triangles that change side)."""
    N = len(loop)
    if N < 3:
        return [], []
    idx = np.arange(N) if closed else np.arange(N - 2)
    a, b, c = loop[idx % N], loop[(idx + 1) % N], loop[(idx + 2) % N]
    st = np.sort(np.stack([a, b, c], 1), axis=1)
    key = (st[:, 0] * n + st[:, 1]) * n + st[:, 2]
    pos = np.clip(np.searchsorted(tri_keys, key), 0, len(tri_keys) - 1)
    same = tri_keys[pos] == key
    if not same.any():
        return [], []
    counts = np.bincount(loop, minlength=0)
    deleted = np.zeros(N, bool)
    flip_tris, out = [], []
    for i in np.flatnonzero(same):   # loop over the few triples of one ring
        j, k = (i + 1) % N, (i + 2) % N
        if deleted[i % N] or deleted[j] or deleted[k]:
            continue
        if counts[loop[j]] > 1:       # pinched ring: leave it
            continue
        deleted[j] = True
        out.append(int(loop[j]))
        flip_tris.append(int(tri_order[pos[i]]))
    return out, flip_tris


def _relax_on_curve(target, ring, ring_edges, cpts, csegs, movable=None, iterations: int = 5, damping: float = 0.5,
                    ring_comp=None, seg_comp=None):
    """Tangential relaxation of the ring points on the polyline (cpts, csegs),
    each kept on the curve of its own component."""
    import igl

    k = ring.size
    pos = np.searchsorted(ring, ring_edges)                  # ring is sorted (np.unique)
    deg = np.bincount(pos.ravel(), minlength=k)
    ok = deg == 2
    if movable is not None:
        ok &= movable
    if not ok.any():
        return target
    nb_sum_idx = pos
    V = np.ascontiguousarray(cpts, np.float64)
    E = np.ascontiguousarray(csegs, np.int64)
    X = target.copy()
    for _ in range(iterations):
        acc = np.zeros_like(X)
        np.add.at(acc, nb_sum_idx[:, 0], X[nb_sum_idx[:, 1]])
        np.add.at(acc, nb_sum_idx[:, 1], X[nb_sum_idx[:, 0]])
        mid = acc / np.maximum(deg, 1)[:, None]
        Y = X[ok] + damping * (mid[ok] - X[ok])
        if ring_comp is None:
            _sq, _i, c = igl.point_mesh_squared_distance(np.ascontiguousarray(Y), V, E)
            X[ok] = np.asarray(c)
            continue
        okid = np.flatnonzero(ok)
        for cc in topology.unique_sorted(ring_comp[okid]):   # a loop over components (few)
            q = ring_comp[okid] == cc
            es = E[seg_comp == cc]
            if len(es):
                _sq, _i, c = igl.point_mesh_squared_distance(np.ascontiguousarray(Y[q]), V, np.ascontiguousarray(es))
                X[okid[q]] = np.asarray(c)
    return X


def _project(X, V, F, qlab=None, flab=None):
    """Closest points of X on the triangles F of V: (points, triangle index,
    barycentric coordinates).  With component labels (``qlab`` per query,
    ``flab`` per triangle) a point is projected only onto its own component, so
    it never jumps to another sheet that passes close by."""
    import igl

    X = np.ascontiguousarray(X, np.float64)
    if qlab is not None and flab is not None and len(topology.unique_sorted(flab)) > 1:
        cp = np.empty_like(X)
        fi = np.empty(len(X), np.int64)
        for lab in topology.unique_sorted(qlab):   # a loop over the buffer's components (few)
            qi = np.flatnonzero(qlab == lab)
            ti = np.flatnonzero(flab == lab)
            _sq, f_l, c_l = igl.point_mesh_squared_distance(np.ascontiguousarray(X[qi]), V, np.ascontiguousarray(F[ti]))
            cp[qi] = np.asarray(c_l, np.float64)
            fi[qi] = ti[np.asarray(f_l, np.int64)]
    else:
        _sq, fi, cp = igl.point_mesh_squared_distance(X, V, F)
        fi = np.asarray(fi, np.int64)
        cp = np.asarray(cp, np.float64)
    tri = F[fi]
    bc = np.asarray(igl.barycentric_coordinates(cp, np.ascontiguousarray(V[tri[:, 0]]), np.ascontiguousarray(V[tri[:, 1]]),
                                                np.ascontiguousarray(V[tri[:, 2]])), np.float64)
    return cp, fi, bc


def _smooth_buffer(P, used, loc_tris, free_loc, V, F, iterations: int, damping: float = 0.5, vlab=None, flab=None):
    """Damped umbrella smoothing of the free buffer points, projected back onto the
    input surface.  A point moves only where the worst of its triangles improves,
    so no triangle gets worse than before the pass."""
    from scipy.sparse import coo_matrix

    from ...kernels.quality import triangle_quality

    k = used.size
    fl = np.flatnonzero(free_loc)
    if fl.size == 0 or iterations <= 0:
        return P
    e = np.concatenate([loc_tris[:, [0, 1]], loc_tris[:, [1, 2]], loc_tris[:, [2, 0]]])
    A = coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(k, k)).tocsr()
    A.data[:] = 1.0
    deg = np.asarray(A.sum(1)).ravel()
    vt = np.repeat(np.arange(len(loc_tris)), 3)
    vv = loc_tris.ravel()

    def vmin(q):
        out = np.full(k, np.inf)
        np.minimum.at(out, vv, q[vt])
        return out

    X = P[used].copy()
    q = triangle_quality(X, loc_tris)
    for _ in range(iterations):
        mean = (A @ X)[fl] / deg[fl, None]
        prop = _project(X[fl] + damping * (mean - X[fl]), V, F, None if vlab is None else vlab[fl], flab)[0]
        move = np.ones(fl.size, bool)
        base = vmin(q)
        for _inner in range(6):   # drop the moves that make any of their triangles worse
            Y = X.copy()
            Y[fl[move]] = prop[move]
            qy = triangle_quality(Y, loc_tris)
            bad_v = np.zeros(k, bool)
            np.logical_or.at(bad_v, vv, (qy < q - 1e-12)[vt] & (qy[vt] < base[vv]))
            drop = move & bad_v[fl]
            if not drop.any():
                break
            move &= ~drop
        if not move.any():
            break
        Y = X.copy()
        Y[fl[move]] = prop[move]
        qy = triangle_quality(Y, loc_tris)
        if qy.min() < q.min() - 1e-12:
            break
        X, q = Y, qy
    P = P.copy()
    P[used] = X
    return P


def harmonic_array(s: Surface, f, sigma: float, *, radius: float | None = None, inside_tag: int = DEFAULT_INSIDE_TAG,
                   outside_tag: int | None = None, invert: bool = False, exclude: Iterable[int] = (),
                   name: str = "array", store_as: str | None = None, project: bool = True,
                   smooth: int = 5, relax: int = 5, min_quality_ratio: float = 0.0) -> tuple[Surface, HarmonicInfo]:
    """Section 2.2, harmonic-array, steps 1–9.

    The vertices of the zig-zag ring Γ_ZIG (simple-array) are moved onto the exact
    level curve Γ_CLIP (closest point, step 5) after the fixing-point correction
    (step 3); the motion is extended by a vector Laplace–Beltrami problem over the
    buffer Σ_* of points within ``radius`` of the ring (eq. 7), zero on its outer
    rings Γ_0.  Moved points are projected back onto the input surface and f is
    re-evaluated there (step 8), then the triangles are tagged (step 9).  Same
    points (moved) and triangles as the input.

    Beyond the paper (both keep every boundary point on f = σ): ``relax`` passes
    even out the boundary points along Γ_CLIP before the extension, and
    ``smooth`` passes relax the free buffer points on the input surface where
    that improves their worst triangle.  ``relax=0, smooth=0`` is the paper's map.

    The result is refused (:class:`OutputRefused`) when a triangle collapsed or the
    worst triangle quality fell below ``min_quality_ratio`` times the input's.
    """
    from ...kernels.distance import point_polyline_distance
    from ...kernels.quality import triangle_quality

    if radius is not None and not radius > 0:
        raise InputError(f"radius {radius:g}: must be positive", param="radius")
    if smooth < 0 or relax < 0:
        raise InputError("smooth and `relax` must be >= 0", param=("smooth", "relax"))
    f = check_array(f, s.n_points, name)
    act = active_cells(s, exclude)
    fv = f[used_vertices(s.triangles[act], s.n_points)]
    check_level(fv, sigma, None, invert, name, strict=True)
    P0, T, n = s.points, s.triangles, s.n_points
    info = HarmonicInfo()
    # step 2: simple-array and its zig-zag ring Γ_ZIG
    inside = inside_cells(cell_values(s, f), sigma, None, invert) & act
    if not inside.any() or not (act & ~inside).any():
        raise InputError(f"value {sigma:g}: the simple-array tag is empty or covers everything; nothing to move")
    info_all = edge_info_sorted(T)
    zig_edges, _ = tag_border_edges(T, inside, act, info_all)
    chains = chain_edges(zig_edges)
    # step 3: fixing-point correction (triples can only be triangles touching the ring)
    near_zig = np.zeros(n, bool)
    near_zig[zig_edges.ravel()] = True
    cand = np.flatnonzero(near_zig[T].sum(1) >= 2)
    tri_keys, tri_order = _triangle_lookup(T[cand], n)
    tri_order = cand[tri_order]
    deleted = []
    side = inside.copy()
    delta_edges = zig_edges
    for _pass in range(8):   # a correction can expose a new triple: repeat until none
        flips = []
        for loop, closed in chains:
            d_ids, f_tris = fixing_point_correction(loop, closed, tri_keys, tri_order, n)
            deleted += d_ids
            flips += [t for t in f_tris if act[t]]
        if not flips:
            break
        side[np.array(flips, np.int64)] ^= True
        # Γ_Δ after the correction: the border of the corrected sides
        delta_edges, _ = tag_border_edges(T, side, act, info_all)
        chains = chain_edges(delta_edges)
    if not len(delta_edges):
        raise InputError(f"value {sigma:g}: no tag boundary left after the fixing-point correction")
    ring = topology.unique_sorted(delta_edges)
    info.ring_points, info.freed_points = int(ring.size), len(set(deleted))
    # step 1: Γ_CLIP; step 5: vector distance d_Δ from Γ_Δ to Γ_CLIP
    cpts, csegs, cvert = level_curve(s, f, sigma, act, return_vertex=True)
    if len(csegs) == 0:
        raise InputError(f"value {sigma:g}: the level curve is empty")
    # closest points on Γ_CLIP of the ring point's own connected component (a
    # surface made of several touching sheets must not pull points across)
    _nc_all, comp = topology.vertex_components(n, T[act])
    seg_comp = comp[cvert]
    target = np.empty((ring.size, 3))
    for c in topology.unique_sorted(comp[ring]):   # a loop over components (few)
        rq = np.flatnonzero(comp[ring] == c)
        sc = np.flatnonzero(seg_comp == c)
        if sc.size == 0:
            target[rq] = P0[ring[rq]]
            continue
        _, target[rq] = point_polyline_distance(P0[ring[rq]], cpts, csegs[sc])
    # ring points on the border of the active region (an open boundary or an
    # excluded tag) slide along that border to where Γ_CLIP crosses it, so the
    # excluded tags and the boundary rings keep their shape; without such a
    # crossing nearby they stay
    act_info = info_all if act.all() else edge_info_sorted(T[act])
    border_e = act_info.edges[act_info.counts == 1]
    on_border = np.zeros(n, bool)
    on_border[border_e.ravel()] = True
    rb = on_border[ring]
    if rb.any():
        g = f - sigma
        ge = g[border_e]
        cr = np.sign(ge[:, 0]) * np.sign(ge[:, 1]) < 0
        zero_v = topology.unique_sorted(border_e[(ge == 0)])
        tt = ge[cr, 0] / (ge[cr, 0] - ge[cr, 1])
        bpts = np.vstack([P0[border_e[cr, 0]] + tt[:, None] * (P0[border_e[cr, 1]] - P0[border_e[cr, 0]]), P0[zero_v]])
        if len(bpts):
            from scipy.spatial import cKDTree

            dd, ii = cKDTree(bpts).query(P0[ring[rb]])
            hmax = float(np.max(np.linalg.norm(P0[border_e[:, 0]] - P0[border_e[:, 1]], axis=1)))
            tgt = np.where((dd <= hmax)[:, None], bpts[ii], P0[ring[rb]])
        else:
            tgt = P0[ring[rb]]
        target[rb] = tgt
    # beyond the paper: closest points can bunch up along Γ_CLIP (a short ring edge
    # squeezes its triangles); relax them along the curve: each ring point moves
    # towards the middle of its two ring neighbours and back onto Γ_CLIP
    if relax > 0:
        target = _relax_on_curve(target, ring, delta_edges, cpts, csegs, ~rb if rb.any() else None, relax,
                                 ring_comp=comp[ring], seg_comp=seg_comp)
    d_delta = target - P0[ring]
    # step 4: buffer Σ_* = triangles within ρ of Γ_Δ (distance to the ring's edges)
    edge_len = np.linalg.norm(P0[zig_edges[:, 0]] - P0[zig_edges[:, 1]], axis=1)
    if radius is None:
        radius = 3.0 * float(np.median(edge_len))
    info.radius = float(radius)
    d0, _ = point_polyline_distance(P0, P0, delta_edges, upper_bound=radius)
    buf = (cell_values(s, d0) <= radius) & act
    near = np.zeros(n, bool)
    near[ring] = True
    near[np.array(deleted, np.int64)] = True
    buf |= near[T].any(1) & act                    # every triangle touching the ring is in Σ_*
    sub_tris = T[buf]
    used = used_vertices(sub_tris, n)
    remap = np.full(n, -1, np.int64)
    remap[used] = np.arange(used.size)
    loc_tris = remap[sub_tris]
    # Γ_0: the outer rings of Σ_* (its boundary, minus Γ_Δ) get φ = 0
    bnd = topology.unique_sorted(topology.edge_info(loc_tris).boundary)
    is_ring_loc = np.zeros(used.size, bool)
    is_ring_loc[remap[ring]] = True
    zero_loc = bnd[~is_ring_loc[bnd]]
    fixed_loc = np.concatenate([remap[ring], zero_loc])
    fixed_val = np.vstack([d_delta, np.zeros((zero_loc.size, 3))])
    info.buffer_points = int(used.size)
    # step 6: vector Laplace-Beltrami problem (one factorisation, three solves)
    phi_loc = np.asarray(_harmonic_solve(P0[used], loc_tris, fixed_loc, fixed_val), np.float64).reshape(used.size, 3)
    phi_loc[remap[ring]] = d_delta                 # imposed values bit-exact
    phi = np.zeros((n, 3))
    phi[used] = phi_loc
    # step 7: warp
    P = P0 + phi
    P[ring] = target
    moved = np.flatnonzero(np.linalg.norm(phi, axis=1) > 0)
    free_moved = np.setdiff1d(topology.unique_sorted(moved), topology.unique_sorted(ring), assume_unique=True)
    f_new = f.copy()
    V = np.ascontiguousarray(P0, np.float64)
    F = np.ascontiguousarray(sub_tris, np.int64)
    _nc, vlab = topology.vertex_components(used.size, loc_tris)
    flab = vlab[loc_tris[:, 0]]
    if project and free_moved.size:
        P[free_moved] = _project(P[free_moved], V, F, vlab[remap[free_moved]], flab)[0]
    # beyond the paper: a few damped umbrella-smoothing passes of the free buffer
    # points (kept on the input surface), accepted only while the buffer's worst
    # triangle improves; the ring and Γ_0 stay fixed
    if smooth and project:
        free_loc = np.ones(used.size, bool)
        free_loc[fixed_loc] = False
        P = _smooth_buffer(P, used, loc_tris, free_loc, V, F, smooth, vlab=vlab, flab=flab)
        free_moved = np.setdiff1d(topology.unique_sorted(used[(P[used] != P0[used]).any(1)]), topology.unique_sorted(ring),
                                  assume_unique=True)
    # step 8: update f: the input's piecewise-linear f evaluated where each moved
    # point lies on the input surface
    if free_moved.size:
        cp, fi, bc = _project(P[free_moved], V, F, vlab[remap[free_moved]], flab)
        f_new[free_moved] = np.einsum("ij,ij->i", bc, f[F[fi]])
    f_new[ring] = sigma                            # Γ_Δ now lies on Γ_CLIP: f = σ there
    # step 9: tag with simple-array on the updated f; triangles with all three
    # vertices on the level keep the corrected side
    cv = f_new[T].mean(1)
    on_level = np.zeros(n, bool)
    on_level[ring] = True
    flat = on_level[T].all(1)
    new_inside = np.where(flat, side, inside_cells(cv, sigma, None, invert)) & act
    info.disagreements = int((new_inside != side)[act].sum())
    if info.disagreements:
        # a free vertex landed on the other side of the level: keep the corrected
        # sides, so every tag-boundary vertex stays on f = σ
        new_inside = side
    out = s.copy()
    out.points = P
    out.tags = base_tags(s, act, outside_tag)
    out.tags[new_inside] = inside_tag
    if store_as:
        out.point_data[store_as] = f_new
    q_in = triangle_quality(P0, T)
    moved_mask = np.zeros(n, bool)
    moved_mask[used] = (P[used] != P0[used]).any(1)
    touched = np.flatnonzero(moved_mask[T].any(1))
    q_out = q_in.copy()
    q_out[touched] = triangle_quality(P, T[touched])
    info.moved_points = int(moved.size + np.setdiff1d(topology.unique_sorted(ring), topology.unique_sorted(moved), assume_unique=True).size)
    info.max_displacement = float(np.linalg.norm(P[used] - P0[used], axis=1).max()) if used.size else 0.0
    info.min_quality_in = float(q_in.min())
    info.min_quality_out = float(q_out.min())
    bedges, _ = tag_border_edges(T, new_inside, act, info_all)
    bv = topology.unique_sorted(bedges)
    info.max_level_error = float(np.abs(f_new[bv] - sigma).max()) if bv.size else 0.0
    info.extra["tag_boundary_points"] = int(bv.size)
    if info.min_quality_out <= 0:
        raise OutputRefused("a triangle collapsed", hint="use a larger `radius` or a value σ farther from the mesh size",
                            param="radius")
    if info.min_quality_out < min_quality_ratio * info.min_quality_in:
        raise OutputRefused(f"the worst triangle quality would fall from {info.min_quality_in:.3f} to "
                            f"{info.min_quality_out:.3f} (below `min_quality_ratio` {min_quality_ratio:g})",
                            hint="σ may be finer than the mesh (use clip-array), or try a larger `radius`",
                            param=("min_quality_ratio", "radius"))
    return out, info
