"""Taubin smoothing that keeps a tagged surface's features: tag borders are smoothed
only along themselves (as curves), their junctions and open boundary rings stay put.

Used before remeshing a segmentation-like (voxel staircase) surface: the steps and
the zig-zag of tag borders that follow voxel faces are what MMG would otherwise keep
as features (every turn of a jagged border becomes a corner MMG never removes)."""

from __future__ import annotations

import numpy as np
from .topology import unique_sorted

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
    _, ntags = _touching_tags(n_points, triangles, tags)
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
    cls = np.where(_apexes(n, cls, edges), 2, cls)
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


#: an inner point with at least this many neighbours, none of them inner, is the apex of a fan
#: (a cap made from the centroid of its ring): the smoothing leaves it where it is
APEX_MIN_VALENCE = 12


def _apexes(n: int, cls: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(n,) bool: the inner points (class 0) with ``APEX_MIN_VALENCE`` neighbours or more, all
    on borders or fixed.  Their Taubin step goes to the mean of their ring alone: a fan's apex
    off its ring went down onto it (a cone-shaped cap 3 mm high lost 8 % of its area in the
    first 5 passes), and there is no voxel noise to remove between a point and curves."""
    inner = cls == 0
    deg = np.bincount(edges.ravel(), minlength=n)
    inner_nb = np.bincount(edges[:, 0], inner[edges[:, 1]], n) + np.bincount(edges[:, 1], inner[edges[:, 0]], n)
    return inner & (deg >= APEX_MIN_VALENCE) & (inner_nb == 0)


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





#: a tag is planar when the area-weighted mean of its unit normals is at least this long
#: (measured on the staircased samples: base bands 0.88-0.90, walls 0.10-0.25)
PLANAR_FLATNESS = 0.8
#: tags meeting at more than this angle (degrees) form a crease that ``sharpen_planar_creases``
#: rebuilds
SHARPEN_MIN_ANGLE = 30.0
#: relaxation steps of the moved points within their planes and crease lines
RELAX_ITERATIONS = 10
#: the other tag's tangent plane comes from its triangles between 1 and FAR_BAND radii of the border
FAR_BAND = 2.0
#: the fillet's half-width, relative to the median edge length (a voxel of the staircase):
#: measured on the staircased lv-wall / biv-wall base bands against their parametric surface,
#: 1.0: -0.3 % / -2.3 %, 1.25: +2.9 % / -0.3 %, 1.5: +5.8 % / +0.1 % once rebuilt
SHARPEN_RADIUS = 1.25
#: a border whose points lie in the planar tag's plane (median distance below this, relative
#: to the median edge length) is a crease that is sharp already (seg-lv-cavity's caps): left alone
SHARP_ALREADY = 0.05
#: a planar tag whose area the rebuild would lower by more than this fraction keeps its
#: points (and the other tags' points moved for it) where they were: rebuilding a rounded
#: crease gives the planar tag back the rim the fillet took, it does not shrink it.  On a small
#: cavity the other tag's tangent plane a few voxels out is tilted by the wall's own curvature,
#: and the line where it meets the cap's plane lies inside the cap (measured: the lv-endo
#: sample's 157 mm² cap, staircased on 1.5 mm voxels, 151 -> 120 mm², -21 %, every size after;
#: on 0.8 mm voxels -2.4 %, where the rebuilt crease still serves MMG better: at 0.02 it was
#: put back, and at size 4 the result had 1.46× the triangles asked and 97.7 % of its edges in
#: [h/2, 2h], against 0.96× and 99.7 % rebuilt)
SHARPEN_MAX_LOSS = 0.05
#: the corners of a planar tag's triangles may spread this much further than their centroids
#: (relative to the median edge length): a staircase's corners lie a little beyond its
#: triangles' centroids (measured: +0.04-0.10 edges), a fan's apex far from its ring while all
#: its triangles' centroids lie at a third of the apex's height (a cone-shaped cap, 4 mm high:
#: centroids within 0.05 mm, corners 4.0 mm)
PLANAR_CORNER_SLACK = 0.5


def _touching_tags(n_points: int, triangles: np.ndarray, tags: np.ndarray):
    """(point, tag) pairs, unique, sorted by point; and the number of tags per point."""
    values, code = np.unique(np.asarray(tags, np.int64), return_inverse=True)
    key = unique_sorted(np.asarray(triangles, np.int64).ravel() * len(values) + np.repeat(code.reshape(-1), 3))
    pt = np.stack([key // len(values), values[key % len(values)]], 1)       # one 1-D sort, not a row sort
    return pt, np.bincount(pt[:, 0], minlength=n_points)


def planar_tags(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, spacing: float):
    """{tag: (unit normal, offset)} of the tags that are planes up to voxel steps: the
    area-weighted mean normal at least ``PLANAR_FLATNESS`` long, and the triangles facing
    within 30° of it lying within a slab of ``min(2 spacing, 0.1 sqrt(area))`` (5-95 %;
    ``spacing``: the input's typical edge length), their corners within
    ``PLANAR_CORNER_SLACK`` spacings more (a fan from a point off the ring is a cone,
    though its triangles' centroids share one height).  The normal is the mean of the normals
    facing within 10° of it (found in three rounds: the fillets and risers tilt the mean of
    all), the offset the area-weighted mean height of those within 30° (a staircase's
    levels either side of the plane, in proportion to where it lies between them)."""
    tris = np.asarray(triangles, np.int64)
    tags = np.asarray(tags)
    nrm = _normals(points, tris)
    a2 = _norm(nrm)
    unit = nrm / np.maximum(a2, 1e-300)[:, None]
    cen = points[tris].mean(1)
    out = {}
    for t in unique_sorted(tags):
        m = tags == t
        area = float(a2[m].sum())
        if area <= 0:
            continue
        v = (nrm[m]).sum(0)
        if np.linalg.norm(v) < PLANAR_FLATNESS * area:
            continue
        nt = v / np.linalg.norm(v)
        for deg in (30.0, 15.0, 10.0):
            # the fillets and risers tilt the mean normal: again over the triangles facing the plane's way
            core = m & (unit @ nt > np.cos(np.radians(deg)))
            if not core.any():
                break
            nt = nrm[core].sum(0)
            nt /= np.linalg.norm(nt)
        core = m & (unit @ nt > np.cos(np.radians(30.0)))
        hc = cen[core] @ nt
        w = a2[core]
        o = np.argsort(hc)
        cw = np.cumsum(w[o]) / w.sum()
        lo, hi = hc[o][np.searchsorted(cw, [0.05, 0.95]).clip(0, len(o) - 1)]
        slab = min(2.0 * spacing, 0.1 * np.sqrt(0.5 * area))
        if hi - lo > slab:
            continue
        hv = (points[tris[core]] @ nt).ravel()        # the corners, a third of the weight each
        o = np.argsort(hv)
        cw = np.cumsum(np.repeat(w, 3)[o]) / (3.0 * w.sum())
        lo, hi = hv[o][np.searchsorted(cw, [0.05, 0.95]).clip(0, len(o) - 1)]
        if hi - lo > slab + PLANAR_CORNER_SLACK * spacing:
            continue
        out[int(t)] = (nt, float((hc * w).sum() / w.sum()))
    return out


def sharpen_planar_creases(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray,
                           fixed: np.ndarray | None = None, radius: float | None = None):
    """Rebuild the sharp creases where a planar tag (a cut plane: a base band, a valve cap)
    meets another tag, as a segmentation's smoothing has rounded them.

    A rounded crease is a fillet split between the two tags at its middle; smoothed
    further it widens, and the thin planar band loses its area on both borders
    (measured: the staircased biv-wall's base band -4 % against the parametric surface
    in the input, -10 % once remeshed).  So: the planar tag's points go onto its plane
    (``planar_tags``), the other tag's points within ``radius`` of the border onto its
    tangent plane further out (the area-weighted plane of its 8 nearest triangles between
    ``radius`` and ``2 radius`` from the border), and the border points onto the line where
    both planes meet (when they meet at more than ``SHARPEN_MIN_ANGLE``, the move at most
    1.5 ``radius``).  A tag whose whole border lies in one plane (a cap on a cut ring) goes
    onto that plane and its border stays.  Junctions of three tags, open rings and ``fixed`` points stay; a point
    whose move would turn a triangle over stays too.  ``radius`` defaults to twice the
    median edge length.  The teeth of a jagged border go first (``_retag_teeth``).
    Returns the new points (a copy) and tags."""
    from scipy.spatial import cKDTree

    from . import quality

    p0 = np.asarray(points, np.float64)
    tris = np.asarray(triangles, np.int64)
    tags = np.asarray(tags)
    n = len(p0)
    p = p0.copy()
    if len(tris) == 0:
        return p, tags
    spacing = float(np.median(quality.edge_lengths(p0, tris)))
    r = SHARPEN_RADIUS * spacing if radius is None else float(radius)
    planes = planar_tags(p0, tris, tags, spacing)
    if not planes:
        return p, tags
    tags = _retag_teeth(n, tris, tags, _rounded_pairs(p0, tris, tags, planes, spacing))
    cls, border_edges, edges = feature_classes(n, tris, tags)
    frozen = cls == 2
    if fixed is not None:
        frozen |= np.asarray(fixed, bool)
    pt, ntags = _touching_tags(n, tris, tags)
    nrm = _normals(p0, tris)
    cen = p0[tris].mean(1)
    moved = np.zeros(n, bool)
    owner = np.full(n, -1, np.int64)           # the planar tag each point was moved for
    proj = np.zeros((n, 3, 3))                 # the directions each moved point may still slide in
    eye = np.eye(3)
    for t, (nt, dt) in planes.items():
        has_t = np.zeros(n, bool)
        has_t[pt[pt[:, 1] == t, 0]] = True
        ring = np.flatnonzero(has_t & (ntags == 2))
        if len(ring):
            hr = p0[ring] @ nt
            if float(hr.max() - hr.min()) < SHARP_ALREADY * spacing:
                # its whole border in one plane: a cap put on a cut ring, whose plane is the
                # ring's (a fan's apex off it lowers its triangles' mean plane towards it)
                dt = float(hr.mean())
        # the planar tag's own points onto its plane
        own = has_t & (ntags == 1) & ~frozen
        p[own] -= ((p0[own] @ nt) - dt)[:, None] * nt
        moved |= own
        owner[own] = t
        proj[own] = eye - np.outer(nt, nt)
        for u in unique_sorted(pt[np.isin(pt[:, 0], np.flatnonzero(has_t)) & (pt[:, 1] != t), 1]):
            if int(u) in planes:
                continue
            has_u = np.zeros(n, bool)
            has_u[pt[pt[:, 1] == u, 0]] = True
            border = np.flatnonzero(has_t & has_u & (ntags == 2))
            if len(border) == 0:
                continue
            if np.median(np.abs(p0[border] @ nt - dt)) < SHARP_ALREADY * spacing:
                continue        # the border lies in the plane: a sharp crease (a cap put on a cut ring)
            # (the same test as _rounded_pairs', after the teeth went)
            tree = cKDTree(p0[border])
            mu = tags == u
            dc, _ = tree.query(cen[mu], distance_upper_bound=FAR_BAND * r)
            far = np.flatnonzero(mu)[(dc >= r) & (dc < FAR_BAND * r)]
            if len(far) < 8:
                continue
            ftree = cKDTree(cen[far])

            def far_plane(x):
                _, j = ftree.query(x, k=8)
                f = far[j]
                w = nrm[f]                          # (q, 8, 3), |w| = 2 area
                nu = w.sum(1)
                nu /= np.maximum(_norm(nu), 1e-300)[:, None]
                aw = _norm(w.reshape(-1, 3)).reshape(f.shape)
                cu = (cen[f] * aw[..., None]).sum(1) / np.maximum(aw.sum(1), 1e-300)[:, None]
                return nu, np.einsum("ij,ij->i", nu, cu)

            cos_max = np.cos(np.radians(SHARPEN_MIN_ANGLE))
            # the other tag's points near the border onto its tangent plane further out
            zone = np.flatnonzero(has_u & (ntags == 1) & ~frozen)
            dz, _ = tree.query(p0[zone], distance_upper_bound=r)
            zone = zone[np.isfinite(dz)]
            if len(zone):
                nu, du = far_plane(p0[zone])
                ok = np.abs(nu @ nt) < cos_max
                zone, nu, du = zone[ok], nu[ok], du[ok]
                p[zone] = p0[zone] - (np.einsum("ij,ij->i", p0[zone], nu) - du)[:, None] * nu
                moved[zone] = True
                owner[zone] = t
                proj[zone] = eye - nu[:, :, None] * nu[:, None, :]
            # the border onto the line where the two planes meet
            b = border[~frozen[border]]
            if len(b):
                nu, du = far_plane(p0[b])
                c = nu @ nt
                ok = np.abs(c) < cos_max
                x = p0[b]
                e1 = x @ nt - dt
                e2 = np.einsum("ij,ij->i", x, nu) - du
                det = np.maximum(1.0 - c * c, 1e-12)
                l1 = (e1 - c * e2) / det
                l2 = (e2 - c * e1) / det
                y = x - l1[:, None] * nt - l2[:, None] * nu
                ok &= _norm(y - x) <= 1.5 * r
                p[b[ok]] = y[ok]
                moved[b[ok]] = True
                d = np.cross(nt, nu[ok])
                d /= np.maximum(_norm(d), 1e-300)[:, None]
                proj[b[ok]] = d[:, :, None] * d[:, None, :]
                # the others at least onto the plane
                rest = b[~ok]
                p[rest] = p0[rest] - ((p0[rest] @ nt) - dt)[:, None] * nt
                moved[rest] = True
                proj[rest] = 0.0
                owner[b] = t
    # the projections crowd points together where the fillet was and put a jagged border's
    # points out of order along the crease: relax the moved points within their plane or
    # along their crease line (borders among border neighbours)
    w_all, _ = _mean_operator(n, edges)
    w_border, _ = _mean_operator(n, border_edges)
    on_b = (cls == 1)[:, None]
    sel = np.flatnonzero(moved)
    for _ in range(RELAX_ITERATIONS):
        target = np.where(on_b, w_border @ p, w_all @ p)
        p[sel] += 0.5 * np.einsum("ijk,ik->ij", proj[sel], target[sel] - p[sel])
    if SHARPEN_MAX_LOSS:
        # a planar tag the rebuild shrank: its points, and those moved for it, put back
        from .topology import tag_areas

        before, after = tag_areas(p0, tris, tags), tag_areas(p, tris, tags)
        shrunk = [t for t in planes if after.get(t, 0.0) < (1.0 - SHARPEN_MAX_LOSS) * before.get(t, 0.0)]
        if shrunk:
            back = np.isin(owner, shrunk)
            p[back] = p0[back]
            moved &= ~back
    # no triangle turned over (against the input's normals averaged over its corners' fans:
    # a riser of a step flattened into the plane may face either way): the points of one
    # that would be keep their place
    from . import topology

    vn = topology.vertex_normals(p0, tris)
    u0 = vn[tris].sum(1)
    for _ in range(10):
        back = _turned_over(p, tris, u0, moved)
        if back is None:
            break
        p[back] = p0[back]
        moved[back] = False
    return p, tags


def _turned_over(p, tris, u0, moved):
    """The moved points of the triangles whose normal at ``p`` turned more than a right
    angle from ``u0`` (per triangle), or None when there are none."""
    bad = np.einsum("ij,ij->i", _normals(p, tris), u0) <= 0.0
    if not bad.any():
        return None
    back = unique_sorted(tris[bad].ravel())
    back = back[moved[back]]
    return back if len(back) else None


def _rounded_pairs(p0, tris, tags, planes, spacing) -> set:
    """(planar tag, other tag) pairs whose border lies off the plane: a rounded crease
    (a border in the plane is sharp already and stays as it is, teeth and all)."""
    pt, ntags = _touching_tags(len(p0), tris, tags)
    out = set()
    for t, (nt, dt) in planes.items():
        has_t = np.zeros(len(p0), bool)
        has_t[pt[pt[:, 1] == t, 0]] = True
        for u in unique_sorted(pt[has_t[pt[:, 0]] & (pt[:, 1] != t), 1]):
            if int(u) in planes:
                continue
            has_u = np.zeros(len(p0), bool)
            has_u[pt[pt[:, 1] == u, 0]] = True
            border = np.flatnonzero(has_t & has_u & (ntags == 2))
            if len(border) and np.median(np.abs(p0[border] @ nt - dt)) >= SHARP_ALREADY * spacing:
                out |= {(int(t), int(u)), (int(u), int(t))}
    return out


def _retag_teeth(n: int, tris: np.ndarray, tags: np.ndarray, pairs: set, rounds: int = 3) -> np.ndarray:
    """The teeth of a jagged border of the (tag, tag) ``pairs`` (a triangle whose three
    corners lie on the border, two of its edges on it) take the tag across those two
    edges: on the rebuilt crease its three corners would lie on one line."""
    from . import topology

    tags = np.array(tags, copy=True)
    if not pairs:
        return tags
    pair_keys = np.array(sorted(a * 2**32 + b for a, b in pairs), np.int64)
    info = topology.edge_info(tris)
    he = info.halfedge_edge.reshape(-1, 3)
    order = np.argsort(info.halfedge_edge, kind="stable")
    start = np.r_[0, np.cumsum(info.counts)[:-1]]
    two = info.counts == 2
    other = np.full((len(info.edges), 2), -1, np.int64)
    other[two, 0] = order[start[two]] // 3
    other[two, 1] = order[start[two] + 1] // 3
    base_degree = np.maximum(_border_degree(n, info, other, tags), 2)
    start_tags = tags.copy()
    for _ in range(rounds):
        # the triangle across each of the three edges
        t_idx = np.arange(len(tris))[:, None]
        o = other[he]
        across = np.where(o[..., 0] == t_idx, o[..., 1], o[..., 0])
        ok = across >= 0
        nb = np.where(ok, tags[np.maximum(across, 0)], tags[:, None])
        diff = nb != tags[:, None]
        # two edges on a border with the same other tag, and a planar tag involved
        cand = diff.sum(1) == 2
        if not cand.any():
            break
        k = np.flatnonzero(cand)
        first = np.argmax(diff[k], 1)
        new = nb[k, first]
        same = (np.where(diff[k], nb[k], new[:, None]) == new[:, None]).all(1)
        inv = np.isin(tags[k].astype(np.int64) * 2**32 + new, pair_keys)
        k, new = k[same & inv], new[same & inv]
        if not len(k):
            break
        tags[k] = new
    # a tooth taken across where the border touches itself pinches it (a point with more
    # than two border edges: the borders either side meet there, and MMG keeps a zero-width
    # strip of the tag between them): the teeth at such a point stay
    for _ in range(3):
        pinch = _border_degree(n, info, other, tags) > base_degree
        bad = pinch[tris].any(1) & (tags != start_tags)
        if not bad.any():
            break
        tags[bad] = start_tags[bad]
    return tags


def _border_degree(n: int, info, other: np.ndarray, tags: np.ndarray) -> np.ndarray:
    """Per point: its edges between two triangles of different tags."""
    two = (other >= 0).all(1)
    b = two & (tags[np.maximum(other[:, 0], 0)] != tags[np.maximum(other[:, 1], 0)])
    return np.bincount(info.edges[b].ravel(), minlength=n)


#: the gap between two sheets of one tag facing each other (a thin cavity: the RV crescent's
#: tips) is searched up to this many median edge lengths
TIP_GAP = 3.0
#: sheets facing each other closer than this (cosine between their normals) form a wedge
TIP_FACING = -0.5
#: a wedge opening below this (degrees) is a parallel gap, not a tip: left alone
TIP_MIN_OPENING = 10.0
#: the same for a thin blade (two sheets of one tag facing away from each other: a thin
#: cavity's own surface, the RV blood pool's crescent tips): its voxels end it as early
#: (measured: the staircased RV cavity on 0.8 mm voxels up to 1.5 mm short along both tips)
TIP_BLADES = True
#: the normals are averaged over this many rings (a staircase's steps tilt them)
TIP_NORMAL_RINGS = 1
#: the sheets' planes come from up to this many of their points within TIP_PLANE_REACH median
#: edge lengths of a point of the rounded end, those at least TIP_PLANE_FROM away (nearer, the
#: sheets bend into the end)
TIP_PLANE_POINTS = 16
TIP_PLANE_REACH = 3.0
TIP_PLANE_FROM = 1.5
#: a point of the rounded end goes this many times its share of the way round the end towards
#: the tip line (1: only one facing along the gap's axis onto it)
TIP_SPREAD = 2.0
#: the rebuilt tip lies at most this many median edge lengths beyond the rounded end
TIP_MAX_REACH = 3.0


def reopen_thin_tips(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray,
                     fixed: np.ndarray | None = None):
    """Rebuild the sharp tips of thin wedge-shaped gaps (the RV cavity's crescent tips
    beside the septum) that a segmentation's voxels closed early and its smoothing rounded.

    Where two sheets of one tag face each other across a gap narrower than ``TIP_GAP``
    median edge lengths and meet at an angle (a wedge opening more than
    ``TIP_MIN_OPENING``), the voxels end the gap where it is about one voxel wide, with a
    rounded end: the wedge's last millimetres of both sheets are lost (measured on the
    staircased biv-wall: RV endocardium 17-31 % short near the tips; the whole tag -1.0 %
    against the parametric surface where the other walls' risers add 1.7 %).  The rounded
    end's points (their normal along the gap, between the two sheets' normals) go onto the
    two sheets' tangent planes (from the sheets' points ``TIP_PLANE_FROM`` to
    ``TIP_PLANE_REACH`` median edge lengths away) extended to where they meet: those past
    ``1 / TIP_SPREAD`` of the way round the end onto the line where the planes meet, the
    others along their sheet's plane towards it, then relaxed within their plane or along
    the line.  Points of tag borders, junctions, open rings and ``fixed`` stay; a point
    whose move would turn a triangle over moves half as far (four times), then stays.
    Measured on the staircased biv-wall after 5 pre-smoothing passes: RV endocardium
    -2.1 -> -0.8 % against the parametric surface, no other tag touched, 0.2 s.

    The tip lines are then made clean curves (``_tip_polylines``: one mesh path per tip line,
    its points fitted along it, its ends carried on to a tag border within reach): as the
    crest points' edges alone they came in 16 pieces with 14 branch points, each end and
    branch a corner MMG keeps (slivers and short edges at the tips).

    With ``TIP_BLADES`` the same for a thin blade, two sheets facing away from each other (the
    thin part is the material: a cavity's own surface, the RV blood pool): its rounded end faces
    towards the tip instead of away.  The tip curve runs through waypoints along its crest
    (``TIP_WAYPOINT``), and a rebuild that makes the surface cross itself is put back there
    (:func:`_uncross`).

    Returns the new points (a copy) and the tip edges (k, 2): one path per tip line, with
    no branch (a crease to keep as a curve)."""
    from scipy.spatial import cKDTree

    from . import quality, topology

    p0 = np.asarray(points, np.float64)
    tris = np.asarray(triangles, np.int64)
    tags = np.asarray(tags)
    n = len(p0)
    p = p0.copy()
    none = np.zeros((0, 2), np.int64)
    if len(tris) == 0:
        return p, none
    spacing = float(np.median(quality.edge_lengths(p0, tris)))
    cls, _, edges = feature_classes(n, tris, tags)
    free = cls == 0
    if fixed is not None:
        free &= ~np.asarray(fixed, bool)
    pt, ntags = _touching_tags(n, tris, tags)
    ptag = np.full(n, -1, np.int64)
    one = ntags == 1
    ptag[pt[one[pt[:, 0]], 0]] = pt[one[pt[:, 0]], 1]
    N = topology.vertex_normals(p0, tris)
    # the normals of a smoothed staircase are noisy (its steps): averaged over a few rings
    w_all, _ = _mean_operator(n, edges)
    for _ in range(TIP_NORMAL_RINGS):
        N = 0.5 * (w_all @ N + N)
    N /= np.maximum(_norm(N), 1e-300)[:, None]
    used = np.zeros(n, bool)
    used[tris.ravel()] = True
    cand = np.flatnonzero(used & (ptag >= 0))
    if len(cand) < 8:
        return p, none
    tree = cKDTree(p0[cand])
    k = min(16, len(cand))
    gap = TIP_GAP * spacing
    d, j = tree.query(p0[cand], k=k, distance_upper_bound=gap)
    ok = np.isfinite(d)
    jj = cand[np.minimum(j, len(cand) - 1)]
    v = cand[:, None]
    dv = p0[jj] - p0[v]
    facing = (np.einsum("ij,ikj->ik", N[cand], N[jj]) < TIP_FACING)
    # across a gap each point lies ahead of the other's normal; across a blade (the thin
    # wedge is the material: a cavity's own surface, normals out of it) behind it
    ahead_c = np.einsum("ikj,ij->ik", dv, N[cand])
    ahead_j = np.einsum("ikj,ikj->ik", -dv, N[jj])
    gap = (ahead_c > 0.25 * spacing) & (ahead_j > 0.25 * spacing)
    across = gap | ((ahead_c < -0.25 * spacing) & (ahead_j < -0.25 * spacing)) if TIP_BLADES else gap
    pair = ok & facing & across & (ptag[jj] == ptag[v])
    has = pair.any(1)
    if not has.any():
        return p, none
    first = np.argmax(pair, 1)                       # the nearest facing point across the gap
    sheet = cand[has]
    partner = jj[has, first[has]]
    # +1 across a gap, -1 across a blade: the side of the wedge the normals point to
    side = np.where(gap[has, first[has]], 1.0, -1.0)
    # the wedge's opening and its axis (into the gap or the blade, away from the tip)
    nv, nu = N[sheet], N[partner]
    axis = (nv + nu) * side[:, None]
    opening = np.degrees(np.arccos(np.clip(-np.einsum("ij,ij->i", nv, nu), -1.0, 1.0)))
    wedge = opening > TIP_MIN_OPENING
    sheet, partner, nv, nu, axis, side = (sheet[wedge], partner[wedge], nv[wedge], nu[wedge], axis[wedge],
                                          side[wedge])
    if len(sheet) < 4:
        return p, none
    axis /= np.maximum(_norm(axis), 1e-300)[:, None]
    is_sheet = np.zeros(n, bool)
    is_sheet[sheet] = True
    # the rounded end: free points beside the sheets' near ends, their normal along the axis
    stree = cKDTree(p0[sheet])
    rest = np.flatnonzero(free & used & ~is_sheet & (ptag >= 0))
    if not len(rest):
        return p, none
    ks = min(TIP_PLANE_POINTS, len(sheet))
    ds, js = stree.query(p0[rest], k=ks, distance_upper_bound=TIP_PLANE_REACH * spacing)
    ds, js = ds.reshape(len(rest), ks), js.reshape(len(rest), ks)
    near = ds[:, 0] < 2.0 * spacing
    rest, ds, js = rest[near], ds[near], js[near]
    j0 = js[:, 0]
    a = axis[j0]
    mid = 0.5 * (p0[sheet[j0]] + p0[partner[j0]])
    # (the rounded end faces away from the tip across a gap, towards it on a blade)
    cap = ((side[j0] * np.einsum("ij,ij->i", N[rest], a) > 0.5) & (np.einsum("ij,ij->i", p0[rest] - mid, a) < 0.0)
           & (ptag[rest] == ptag[sheet[j0]]))
    rest, ds, js, a = rest[cap], ds[cap], js[cap], a[cap]
    if not len(rest):
        return p, none
    # the two sheets' planes from the nearest sheet points and their partners, each put on
    # the side of the first one's normal
    # (the sheets' planes from their points further from the end: the nearest bend into it)
    valid = np.isfinite(ds)
    far = valid & (ds >= TIP_PLANE_FROM * spacing)
    valid = np.where(far.any(1)[:, None], far, valid)
    jsv = np.where(valid, js, js[:, :1])
    b = N[sheet[js[:, 0]]] - N[partner[js[:, 0]]]
    own_a = np.einsum("ikj,ij->ik", N[sheet[jsv]], b) > 0
    pa = np.where(own_a[..., None], p0[sheet[jsv]], p0[partner[jsv]])
    pb = np.where(own_a[..., None], p0[partner[jsv]], p0[sheet[jsv]])
    na = np.where(own_a[..., None], N[sheet[jsv]], N[partner[jsv]])
    nb = np.where(own_a[..., None], N[partner[jsv]], N[sheet[jsv]])
    wv = valid[..., None].astype(np.float64)
    na = (na * wv).sum(1)
    nb = (nb * wv).sum(1)
    na /= np.maximum(_norm(na), 1e-300)[:, None]
    nb /= np.maximum(_norm(nb), 1e-300)[:, None]
    cnt = wv.sum(1)
    ca = (pa * wv).sum(1) / cnt
    cb = (pb * wv).sum(1) / cnt
    da, db = np.einsum("ij,ij->i", na, ca), np.einsum("ij,ij->i", nb, cb)
    c = np.einsum("ij,ij->i", na, nb)
    good = -c < np.cos(np.radians(TIP_MIN_OPENING))
    x = p0[rest]
    e1 = np.einsum("ij,ij->i", x, na) - da
    e2 = np.einsum("ij,ij->i", x, nb) - db
    det = np.maximum(1.0 - c * c, 1e-12)
    l1 = (e1 - c * e2) / det
    l2 = (e2 - c * e1) / det
    on_line = x - l1[:, None] * na - l2[:, None] * nb      # the nearest point of the tip line
    # how far round the end a point lies: 0 facing like sheet A, 1 along the axis, 2 like B
    nr = N[rest]
    fa = np.arccos(np.clip(np.einsum("ij,ij->i", nr, na), -1.0, 1.0))
    fb = np.arccos(np.clip(np.einsum("ij,ij->i", nr, nb), -1.0, 1.0))
    side_a = fa <= fb
    f = np.where(side_a, fa, fb) / np.maximum(0.5 * (fa + fb), 1e-12)
    n_side = np.where(side_a[:, None], na, nb)
    d_side = np.where(side_a, e1, e2)
    on_plane = x - d_side[:, None] * n_side
    target = on_plane + np.clip(TIP_SPREAD * f, 0.0, 1.0)[:, None] * (on_line - on_plane)
    # the tip must lie ahead of the end (against the axis), within reach
    reach = _norm(target - x)
    good &= (reach <= TIP_MAX_REACH * spacing) & (np.einsum("ij,ij->i", on_line - x, a) < 0.0)
    rest, target, f = rest[good], target[good], f[good]
    na, nb, n_side = na[good], nb[good], n_side[good]
    if not len(rest):
        return p, none
    p[rest] = target
    moved = np.zeros(n, bool)
    moved[rest] = True
    on_crest = TIP_SPREAD * f >= 1.0
    crest = np.zeros(n, bool)
    crest[rest[on_crest]] = True
    # the per-point planes put a jagged end's points out of order: relax them within their
    # plane, and the tip's points along its line among their tip neighbours
    line = np.cross(na, nb)
    line /= np.maximum(_norm(line), 1e-300)[:, None]
    proj = np.where(on_crest[:, None, None], line[:, :, None] * line[:, None, :],
                    np.eye(3) - n_side[:, :, None] * n_side[:, None, :])
    ce = edges[crest[edges[:, 0]] & crest[edges[:, 1]]]
    w_crest, deg_crest = _mean_operator(n, ce)
    along = (deg_crest == 2)[rest][:, None]
    for _ in range(RELAX_ITERATIONS):
        goal = np.where(along, (w_crest @ p)[rest], (w_all @ p)[rest])
        p[rest] += 0.5 * np.einsum("ijk,ik->ij", proj, goal - p[rest])
    half = np.zeros(n, np.int64)
    # no triangle turned over (more than a right angle from where it faced)
    u0 = _normals(p0, tris)
    for _ in range(12):
        back = _turned_over(p, tris, u0, moved)
        if back is None:
            break
        # half the move, four times at most, then none
        give_up = back[half[back] >= 3]
        p[back] = 0.5 * (p0[back] + p[back])
        half[back] += 1
        crest[back] = False
        p[give_up] = p0[give_up]
        moved[give_up] = False
    allowed = free & used & (ptag >= 0)
    target = (cls > 0) | ~free
    before = p.copy()
    tip = _tip_polylines(p, edges, crest & allowed, allowed, ptag, spacing, target & used)
    # the tip curve's fit (``_fit_along``) turns no triangle over either
    onto = p.copy()
    shift = np.zeros(n, np.int64)
    for _ in range(6):
        bad = np.einsum("ij,ij->i", _normals(p, tris), u0) <= 0.0
        if not bad.any():
            break
        back = unique_sorted(tris[bad].ravel())
        back = back[np.any(onto[back] != before[back], 1)]
        if not len(back):
            break
        shift[back] += 1
        f = 0.5 ** shift[back]
        f[shift[back] >= 4] = 0.0
        p[back] = before[back] + f[:, None] * (onto[back] - before[back])
    return _uncross(p0, p, tris, tip)


#: rounds of :func:`_uncross` (each puts back the moved points of the triangles still crossing;
#: 0: none), and the times a point goes half the way back before it goes all of it
TIP_UNCROSS_ROUNDS = 5
TIP_UNCROSS_HALVINGS = 3


def _uncross(p0: np.ndarray, p: np.ndarray, tris: np.ndarray, tip: np.ndarray):
    """The rebuild put back where it makes the surface cross itself: the moved points of the
    triangles in new crossings (pairs with a moved triangle that ``p0`` does not have) go half
    the way back to ``p0`` (a few times), then all of it; the tip edges at a point put back
    all the way are dropped.  (A thin blade's rebuilt tip crossed its other sheet: the
    staircased RV cavity on 1 mm voxels, 6 pairs left after MMG at size 2; 5 points rebuilt
    without a tip line on 1.3 mm voxels made the pre-smoothing cross, which MMG could not undo.)"""
    from .intersect import pair_keys, self_intersecting_pairs
    from .topology import nonzero_rows

    base = None
    back_all = np.zeros(len(p), bool)
    halved = np.zeros(len(p), np.int64)
    for _ in range(TIP_UNCROSS_ROUNDS):
        moved = nonzero_rows(p - p0)
        if not moved.any():
            break
        groups = np.where(moved[tris].any(1), 3, 1).astype(np.uint8)
        pairs = self_intersecting_pairs(p, tris, groups=groups)
        if not len(pairs):
            break
        if base is None:          # the input's own crossings among the triangles that can move
            base = pair_keys(self_intersecting_pairs(p0, tris, groups=groups), len(tris))
        pairs = pairs[~np.isin(pair_keys(pairs, len(tris)), base)]
        if not len(pairs):
            break
        back = np.zeros(len(p), bool)
        back[tris[pairs.ravel()].ravel()] = True
        back &= moved
        # half the way back, then all of it
        last = halved[back] >= TIP_UNCROSS_HALVINGS
        idx = np.flatnonzero(back)
        p[idx] = np.where(last[:, None], p0[idx], 0.5 * (p0[idx] + p[idx]))
        halved[idx] += 1
        back_all[idx[last]] = True
    if back_all.any() and len(tip):
        tip = tip[~(back_all[tip[:, 0]] | back_all[tip[:, 1]])]
    return p, tip


#: the tip curve's points go onto a local linear fit of its crest points along it, over this
#: many median edge lengths (Gaussian width): the mesh path zig-zags about the crest, and
#: runs over the rounded end where the rebuild gave up
TIP_FIT = 1.5
TIP_FIT_MAX = 1.0


def _fit_along(p: np.ndarray, path: np.ndarray, on_crest: np.ndarray, spacing: float) -> None:
    """Move the points of ``path`` (in place) onto the local linear (Gaussian-weighted, width
    ``TIP_FIT`` median edge lengths) fit of its crest points' positions against arc length."""
    if on_crest.sum() < 3:
        return
    x = p[path]
    s = np.r_[0.0, np.cumsum(_norm(np.diff(x, axis=0)))]
    sc, xc = s[on_crest], x[on_crest]
    ds = sc[None, :] - s[:, None]                              # (m, c)
    w = np.exp(-0.5 * (ds / (TIP_FIT * spacing)) ** 2)
    s0, s1, s2 = w.sum(1), (w * ds).sum(1), (w * ds * ds).sum(1)
    det = s0 * s2 - s1 * s1
    m0 = w @ xc
    m1 = (w * ds) @ xc
    ok = det > 1e-12 * np.maximum(s0 * s2, 1e-300)
    a = np.where(ok[:, None], (s2[:, None] * m0 - s1[:, None] * m1) / np.where(ok, det, 1.0)[:, None],
                 m0 / np.maximum(s0, 1e-300)[:, None])
    # at most TIP_FIT_MAX median edge lengths: across a gap of the crest the path runs over
    # the rounded end, and pulled further onto the line there it pinches the wedge (MMG crossed it)
    d = a - x
    ln = _norm(d)
    cap = TIP_FIT_MAX * spacing
    p[path] = x + d * np.minimum(1.0, cap / np.maximum(ln, 1e-300))[:, None]


#: rebuilt crest points closer than this many median edge lengths belong to one tip line
TIP_LINK = 8.0
#: a tip line shorter than this many median edge lengths is left out (kept as surface)
TIP_MIN_LENGTH = 4.0
#: on the mesh path along a tip line, an edge not between two crest points costs this many
#: times its length (the path follows the crest and bridges its gaps the short way)
TIP_OFF_CREST_COST = 4.0
#: the tip's mesh path runs through points of its crest chain (the spanning tree's longest path)
#: this many median edge lengths apart: one cheapest path between the chain's two ends cut
#: across the sheet where the crest bends (the RV cavity's two tips meeting at its apex: 88
#: median edges off the crest, kept by MMG as a crease where there is none)
TIP_WAYPOINT = 3.0
#: a tip line's end within this many median edge lengths of a tag border (or a fixed point) is
#: carried on to it: a corner MMG keeps just short of the border leaves short edges between
TIP_END_SNAP = 3.0


def _mesh_path_along(mesh, chain: np.ndarray, along: np.ndarray, spacing: float) -> np.ndarray | None:
    """The cheapest mesh path through waypoints of ``chain`` (mesh nodes in order, ``along``
    their distance along it), one every ``TIP_WAYPOINT`` median edge lengths, each leg the
    cheapest path between two waypoints; loops where a leg turns back on the last one are
    cut out.  None when a leg has no path within reach."""
    from .geodesic import shortest_paths

    pick = [0]
    for k in range(1, len(chain)):
        if along[k] - along[pick[-1]] >= TIP_WAYPOINT * spacing:
            pick.append(k)
    if pick[-1] != len(chain) - 1:
        pick.append(len(chain) - 1)
    way = chain[pick]
    reach = 2.0 * TIP_OFF_CREST_COST * (TIP_WAYPOINT + TIP_LINK) * spacing
    legs = shortest_paths(mesh, way[:-1], way[1:], limit=reach, directed=True)
    if any(leg is None for leg in legs):
        return None
    path: list[int] = [int(way[0])]
    at: dict[int, int] = {int(way[0]): 0}
    for leg in legs:
        for v in leg[1:].tolist():
            if v in at:                       # back on the path: the loop goes
                for u in path[at[v] + 1:]:
                    del at[u]
                del path[at[v] + 1:]
            else:
                at[v] = len(path)
                path.append(v)
    return np.array(path, np.int64)


def _tip_polylines(p: np.ndarray, edges: np.ndarray, crest: np.ndarray, allowed: np.ndarray,
                   ptag: np.ndarray, spacing: float, stop: np.ndarray | None = None) -> np.ndarray:
    """The rebuilt tips as clean curves: one mesh path per tip line, edges (k, 2).

    The crest points of a rebuilt tip come out in pieces (where a move was given up) and
    with branches (a crest two points wide): given as such to MMG, every end and branch
    point is a corner it keeps, with short edges and slivers around it.  So: the crest
    points within ``TIP_LINK`` median edge lengths of each other form one tip line; its two
    ends are those of the longest path of their (Euclidean) minimum spanning tree; the tip is
    the cheapest mesh path between them over ``allowed`` points of the line's tag near it
    (crest to crest edges at their length, others ``TIP_OFF_CREST_COST`` times theirs).
    An end within ``TIP_END_SNAP`` median edge lengths of a ``stop`` point (a tag border, a
    fixed point) goes on to the nearest one."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
    from scipy.spatial import cKDTree

    from .geodesic import predecessor_path

    none = np.zeros((0, 2), np.int64)
    c = np.flatnonzero(crest)
    if len(c) < 3:
        return none
    link = TIP_LINK * spacing
    ctree = cKDTree(p[c])
    pairs = ctree.query_pairs(link, output_type="ndarray")
    if not len(pairs):
        return none
    pairs = pairs[ptag[c[pairs[:, 0]]] == ptag[c[pairs[:, 1]]]]
    w = _norm(p[c[pairs[:, 0]]] - p[c[pairs[:, 1]]]) + 1e-12 * spacing
    g = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(len(c), len(c))).tocsr()
    n_comp, lab = connected_components(g, directed=False)
    tree = minimum_spanning_tree(g)
    tree = (tree + tree.T).tocsr()
    # the mesh graph over the allowed points near the crest
    near = np.zeros(len(p), bool)
    cand = np.flatnonzero(allowed)
    d, _ = ctree.query(p[cand], distance_upper_bound=link)
    near[cand[np.isfinite(d)]] = True
    ev = edges[near[edges[:, 0]] & near[edges[:, 1]] & (ptag[edges[:, 0]] == ptag[edges[:, 1]])]
    snap = np.zeros((0, 2), np.int64)
    if stop is not None and TIP_END_SNAP > 0:
        # edges from the allowed points onto the stop points beside them
        st = stop[edges[:, 0]] ^ stop[edges[:, 1]]
        snap = edges[st & (near[edges[:, 0]] | near[edges[:, 1]])]
        near[snap.ravel()] = True
    if not len(ev):
        return none
    sub = np.flatnonzero(near)
    local = np.full(len(p), -1, np.int64)
    local[sub] = np.arange(len(sub))
    cost = _norm(p[ev[:, 0]] - p[ev[:, 1]]) * np.where(crest[ev[:, 0]] & crest[ev[:, 1]], 1.0, TIP_OFF_CREST_COST)
    mesh = coo_matrix((cost, (local[ev[:, 0]], local[ev[:, 1]])), shape=(len(sub), len(sub))).tocsr()
    mesh = mesh + mesh.T
    if len(snap):
        sc = _norm(p[snap[:, 0]] - p[snap[:, 1]]) * TIP_OFF_CREST_COST
        both = coo_matrix((sc, (local[snap[:, 0]], local[snap[:, 1]])), shape=(len(sub), len(sub))).tocsr()
        both = both + both.T
        stop_local = np.flatnonzero(stop[sub])
        reach = TIP_END_SNAP * spacing * TIP_OFF_CREST_COST
    out = []
    for k in range(n_comp):            # a few tip lines
        mem = np.flatnonzero(lab == k)
        if len(mem) < 3:
            continue
        d0 = dijkstra(tree, indices=mem[0])
        a = mem[np.argmax(np.where(np.isfinite(d0[mem]), d0[mem], -1.0))]
        d1, pred1 = dijkstra(tree, indices=a, return_predecessors=True)
        b = mem[np.argmax(np.where(np.isfinite(d1[mem]), d1[mem], -1.0))]
        if d1[b] < TIP_MIN_LENGTH * spacing:
            continue
        chain = predecessor_path(pred1, a, b)
        path = _mesh_path_along(mesh, local[c[chain]], d1[chain], spacing)
        if path is None:
            continue
        path = sub[path]
        if TIP_FIT:
            _fit_along(p, path, crest[path], spacing)
        if len(snap):
            # each end on to the nearest stop point within reach, over the sheet and one last edge
            ends = []
            for e in (path[0], path[-1]):
                de, pe = dijkstra(mesh + both, indices=local[e], return_predecessors=True, limit=reach)
                if not len(stop_local) or not np.isfinite(de[stop_local]).any():
                    ends.append(np.zeros(0, np.int64))
                    continue
                q = int(stop_local[np.argmin(de[stop_local])])
                if _norm((p[sub[q]] - p[e])[None])[0] > TIP_END_SNAP * spacing:
                    ends.append(np.zeros(0, np.int64))
                    continue
                ends.append(sub[predecessor_path(pe, local[e], q)[:0:-1]])   # from q, e left out
            path = np.r_[ends[0], path, ends[1][::-1]]
        out.append(np.stack([path[:-1], path[1:]], 1))
    return np.vstack(out) if out else none


__all__ = ["smooth_keeping_features", "feature_classes", "planar_tags", "sharpen_planar_creases",
           "reopen_thin_tips", "TAUBIN"]
