"""Capping: close boundary rings (vessel in/outlets, valve orifices) with flat caps
that reuse the ring's vertices, so a mesh of the capped surface still conforms
along the ring."""

from __future__ import annotations

import numpy as np

#: how a ring is filled: ``fan`` (triangles from the ring's centroid to each ring edge), ``mesh``
#: (the ring's polygon meshed by MMG2D in its best-fit plane, interior points added), ``auto``
#: (the fan unless it would fold)
CAP_FILLS = ("auto", "fan", "mesh")
#: a fan triangle whose area in the ring's plane is below this share of the cap's mean folds
#: (turned over, or a needle of no area lying on its neighbours)
FAN_MIN_AREA = 1e-3


def _orient2d(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def ear_clip(points: np.ndarray, loop: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Triangles (point ids) of the planar polygon ``loop``, boundary points only
    (as a hole filler caps an orifice), each wound so that its normal is ``normal``.

    Ear clipping in the plane: at each step the ear of best shape among the
    convex corners whose triangle holds no other polygon vertex (on its border
    counts: no T-junctions); collinear corners of the staircase are never ears."""
    u, v = _axes(normal)
    q = np.c_[points[loop] @ u, points[loop] @ v]
    from ..kernels.topology import polygon_signed_area

    if polygon_signed_area(q) < 0:
        loop, q = loop[::-1], q[::-1]
    tiny = 1e-10 * float(np.ptp(q, 0).max()) ** 2
    idx = np.arange(len(loop))
    tris = []
    while len(idx) > 3:      # one cap ring: O(n) steps of O(n^2) array work
        p, prev, nxt = q[idx], q[np.roll(idx, 1)], q[np.roll(idx, -1)]
        convex = _orient2d(prev, p, nxt) > tiny
        cand = np.flatnonzero(convex)
        a, b, c = prev[cand][:, None], p[cand][:, None], nxt[cand][:, None]
        x = p[None, :, :]
        inside = (_orient2d(a, b, x) >= 0) & (_orient2d(b, c, x) >= 0) & (_orient2d(c, a, x) >= 0)
        k = len(idx)
        own = (np.arange(k)[None, :] == cand[:, None]) | (np.arange(k)[None, :] == ((cand - 1) % k)[:, None]) \
            | (np.arange(k)[None, :] == ((cand + 1) % k)[:, None])
        ears = cand[~(inside & ~own).any(1)]
        if len(ears) == 0:
            from ..errors import MeshError

            raise MeshError("the ring is not a simple polygon in its plane: no ear to cut")
        pa, pb, pc = q[idx[(ears - 1) % k]], q[idx[ears]], q[idx[(ears + 1) % k]]
        area = 0.5 * _orient2d(pa, pb, pc)
        l2 = ((pb - pa) ** 2).sum(1) + ((pc - pb) ** 2).sum(1) + ((pa - pc) ** 2).sum(1)
        best = int(ears[np.argmax(area / l2)])
        tris.append([idx[(best - 1) % k], idx[best], idx[(best + 1) % k]])
        idx = np.delete(idx, best)
    tris.append(list(idx))
    return loop[np.asarray(tris, np.int64)]


#: rings up to this many points are ear-clipped where MMG2D cannot mesh them (the clipping is
#: O(n³) numpy work; measured on a zig-zag circle: 250 points 0.07 s, 500 0.5 s, 1,000 3.4 s)
EAR_CLIP_MAX_POINTS = 1000


def _axes(normal) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes (u, v) of the plane of ``normal``, (u, v, normal) right-handed."""
    normal = np.asarray(normal, np.float64)
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def _plane_coords(r):
    """(n, 2) coordinates of the ring's points in its best-fit plane (u, v, normal right-handed,
    so the ring runs counter-clockwise), and the axes (u, v)."""
    u, v = _axes(r.normal)
    d = r.points - r.centroid
    return np.c_[d @ u, d @ v], u, v


def fan_folds(r, q: np.ndarray | None = None) -> bool:
    """Whether the fan from the ring's centroid would fold: a triangle turned over or of no
    area in the ring's plane (a jagged ring, e.g. a segmentation's cut, is not star-shaped
    about its centroid).  ``q``: the ring's plane coordinates when known."""
    if q is None:
        q = _plane_coords(r)[0]
    a = q[:, 0] * np.roll(q[:, 1], -1) - np.roll(q[:, 0], -1) * q[:, 1]    # 2 × signed area, per ring edge
    total = float(a.sum())
    if not total > 0:
        return True
    return bool((a < FAN_MIN_AREA * total / len(a)).any())


#: MMG2D's gradation away from the ring's edges (which a segmentation's cut makes short)
CAP_GRADATION = 1.3


#: seconds MMG2D may take on one cap (a few milliseconds normally; on a polygon that crosses
#: itself it ran for ever, so the polygon is tested first and the child stopped after this)
MMG2D_TIMEOUT = 60


def simple_polygon(q: np.ndarray) -> bool:
    """Whether the closed polygon ``q`` (n, 2) is simple: no two of its edges that are not
    neighbours meet (a vectorised test of all pairs, by blocks)."""
    n = len(q)
    if n < 3:
        return False
    a, b = q, np.roll(q, -1, axis=0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    idx = np.arange(n)
    rows = max(1, (1 << 22) // n)             # blocks of ~4M pairs (bounded memory for any ring)
    for s in range(0, n, rows):
        i = idx[s:s + rows, None]
        # bounding boxes first, then the orientations of each edge's ends against the other
        box = ((lo[i, 0] <= hi[None, :, 0]) & (lo[None, :, 0] <= hi[i, 0])
               & (lo[i, 1] <= hi[None, :, 1]) & (lo[None, :, 1] <= hi[i, 1]))
        near = (idx[None, :] == i) | (idx[None, :] == (i + 1) % n) | (idx[None, :] == (i - 1) % n)
        ii, jj = np.nonzero(box & ~near)
        if not len(ii):
            continue
        ii = ii + s
        p, r = a[ii], b[ii] - a[ii]
        qq, t = a[jj], b[jj] - a[jj]

        def orient(o, d, x):
            return d[:, 0] * (x[:, 1] - o[:, 1]) - d[:, 1] * (x[:, 0] - o[:, 0])

        d1, d2 = orient(p, r, qq), orient(p, r, qq + t)
        d3, d4 = orient(qq, t, p), orient(qq, t, p + r)
        if ((d1 * d2 <= 0) & (d3 * d4 <= 0)).any():
            return False
    return True


def _mmg2d(q: np.ndarray, size: float):
    """MMG2D on the polygon ``q`` (n, 2) (its edges required): (vertices, triangles), or None
    where MMG2D says it failed.  Run in a forked child (:func:`_mesh_cap`): on some polygons
    MMG2D crashes, and its signal handler ends the process (measured on a polar staircase ring
    of 106 points); its messages go nowhere."""
    import os

    import mmgpy

    import signal

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)    # the child ends at the alarm, a crash to the parent
    signal.alarm(MMG2D_TIMEOUT)
    n = len(q)
    m = mmgpy.MmgMesh2D()
    m.set_mesh_size(vertices=n, triangles=0, edges=n)
    m.set_vertices(np.ascontiguousarray(q, np.float64))
    m.set_edges(np.ascontiguousarray(np.c_[np.arange(n), (np.arange(n) + 1) % n], np.int32))
    m.set_required_edges(np.arange(n, dtype=np.int32))
    info = m.remesh(verbose=-1, hmax=float(size), hgradreq=CAP_GRADATION, hgrad=CAP_GRADATION)
    if int(info.get("return_code", 0)) != 0:
        return None
    return (np.asarray(m.get_vertices(), np.float64).reshape(-1, 2),
            np.asarray(m.get_triangles(), np.int64).reshape(-1, 3))


def _mesh_cap(r, size: float, q: np.ndarray, u: np.ndarray, v: np.ndarray):
    """The ring's polygon, ``q`` in its best-fit plane (axes ``u``, ``v``; a simple polygon:
    the caller tests it), meshed by MMG2D, the ring's edges required, with edges up to
    ``size`` (the surface's median edge), graded by ``CAP_GRADATION`` from the ring's own; the
    interior points lifted off the plane by the harmonic extension of the ring's heights
    (``point_fields.dirichlet_solve``: flat for a planar ring, a smooth saddle for a
    saddle-shaped one).  Returns (interior points (k, 3), triangles (m, 3) over ring positions
    0..n-1 and interior points n.., wound against the ring's direction), or None where MMG2D
    fails or crashes, or its mesh is not the polygon."""
    from ..kernels.parallel import run_isolated

    n = len(q)
    try:
        res = run_isolated(_mmg2d, q, size)
    except Exception:  # noqa: BLE001 - MMG2D refused or crashed (ChildCrashed): the caller falls back
        return None
    if res is None:
        return None
    V, T = res
    if len(V) < n or not np.allclose(V[:n], q, rtol=0.0, atol=1e-9 * (1.0 + float(np.abs(q).max()))):
        return None          # the ring's points must come back first, as given
    d = V[T]
    a = (d[:, 1, 0] - d[:, 0, 0]) * (d[:, 2, 1] - d[:, 0, 1]) - (d[:, 1, 1] - d[:, 0, 1]) * (d[:, 2, 0] - d[:, 0, 0])
    from ..kernels.topology import polygon_signed_area

    if (a <= 0).any() or not np.isclose(0.5 * a.sum(), polygon_signed_area(q), rtol=1e-6):
        return None          # turned over or not the polygon: not a cap
    nrm = np.asarray(r.normal, np.float64)
    h = np.zeros(len(V))
    ring_h = (r.points - r.centroid) @ nrm
    if len(V) > n and np.abs(ring_h).max() > 0:
        from ..kernels.point_fields import dirichlet_solve

        h = dirichlet_solve(np.c_[V, np.zeros(len(V))], T, np.arange(n), ring_h, what="cap heights")[:, 0]
    inner = V[n:]
    pts = r.centroid + inner[:, :1] * u + inner[:, 1:2] * v + h[n:, None] * nrm
    # MMG2D's triangles run counter-clockwise, as the ring does: reversed, as the cap must
    return pts, T[:, ::-1].copy()


def cap_rings(surface, rings: list[str] | None = None, tag: int | None = None, fill: str = "auto"):
    """Close the chosen boundary rings (all when None).  ``fill="fan"``: a fan of
    triangles from the ring's centroid (one point added per cap); ``"mesh"``: the ring's
    polygon meshed in its best-fit plane by MMG2D at the ring's edge length (regular
    triangles, interior points added, lifted to a harmonic surface through a ring that is
    not planar); ``"auto"`` (default): the fan, unless it would fold (a jagged ring not
    star-shaped about its centroid, as segmentations' cuts are), then the mesh (or, where
    MMG2D cannot mesh the polygon, its ears: ``ear_clip``, no point added; failing that the
    fan, reported as folded).  The
    ring's own vertices and edges are reused and the caps oriented with the surface.
    Each cap gets ``tag``, or its own tag (one above the largest, in ring order) when None.
    Returns (surface, [(ring label, cap tag, triangles, fill used: "fan", "mesh", "ears" or
    "fan, folded")])."""
    from ..errors import InputError, MeshError
    from ..mesh import Surface
    from ..kernels.rings import extract_rings, select_ring

    if fill not in CAP_FILLS:
        raise InputError(f"cap fill {fill!r}: use one of {', '.join(CAP_FILLS)}", param="fill")
    all_rings = extract_rings(surface)
    if not all_rings:
        raise InputError("the surface is closed: no ring to cap")
    chosen = all_rings if not rings else [select_ring(all_rings, s, None, what="rings") for s in rings]
    labels = [r.label for r in chosen]
    if len(set(labels)) != len(labels):
        raise InputError("a ring is chosen twice", hint="rings: " + ", ".join(labels))
    tags = surface.with_tags_or(1)
    next_tag = int(tags.max()) + 1 if len(tags) else 1
    pts, tris, ctags, report = [surface.points], [surface.triangles], [tags], []
    n = surface.n_points
    added: list[tuple[np.ndarray, int]] = []          # (ring vertices, points added) per cap
    size = 0.0
    if fill != "fan":
        from ..kernels.quality import median_edge_length

        size = median_edge_length(surface.points, surface.triangles)
    for i, r in enumerate(chosen):
        v = np.asarray(r.vertices)
        t = tag if tag is not None else next_tag + i
        how = "fan"
        q, u, w = _plane_coords(r)
        folds = fill != "fan" and fan_folds(r, q)
        meshed = None
        if (fill == "mesh" or folds) and simple_polygon(q):
            meshed = _mesh_cap(r, size, q, u, w) if size > 0 else None
            if meshed is None and folds and r.n_points <= EAR_CLIP_MAX_POINTS:
                try:       # no point added: the ring's polygon cut into ears in its plane
                    meshed = (np.zeros((0, 3)), ear_clip(np.c_[q, np.zeros(len(q))], np.arange(r.n_points),
                                                          -np.array([0.0, 0.0, 1.0])))
                    how = "ears"
                except MeshError:
                    meshed = None
        if meshed is not None:
            inner, T = meshed
            ids = np.concatenate([v, n + np.arange(len(inner))])
            cap = ids[T]
            pts.append(inner)
            how = "mesh" if how == "fan" else how
        else:
            how = "fan, folded" if folds else "fan"
            # the ring runs along the triangles' orientation: the cap uses each edge reversed
            inner = r.points.mean(0)[None, :]
            cap = np.stack([np.roll(v, -1), v, np.full(len(v), n)], axis=1)
            pts.append(inner)
        n += len(inner)
        added.append((v, len(inner)))
        tris.append(cap)
        ctags.append(np.full(len(cap), t, np.int32))
        report.append((r.label, int(t), len(cap), how))
    P = np.vstack(pts)
    out = Surface(P, np.vstack(tris).astype(np.int64), np.concatenate(ctags).astype(np.int32))
    for k, a in surface.point_data.items():  # the added points take the ring's mean value
        a = np.asarray(a)
        extra = [np.repeat(a[ring].mean(0, keepdims=True), cnt, axis=0) for ring, cnt in added]
        out.point_data[k] = np.concatenate([a] + [e.astype(a.dtype) for e in extra])
    return out, report
