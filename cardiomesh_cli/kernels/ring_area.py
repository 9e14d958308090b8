"""The enclosed area of a planar tag border kept through remeshing.

A remesher keeps a border curve as a polyline through some of its points: on a curved
border every new edge is a chord, inside the curve where it bends, so a planar cap (a
valve plane, a cut) loses the segments between its chords and its ring (on a
segmentation's jagged ring, whose wiggles the chords cut across: 0.3-0.6 % of the cap in
MMG's pass on seg-lv-cavity's caps at size 1.5).  :func:`restore_ring_areas` moves each
point of such a ring, in the ring's plane and across the ring, by the area its two chords
lost against the ring the remesher was given, over their length: the ring then encloses
that ring's area, chord by chord.
"""

from __future__ import annotations

import numpy as np

#: a ring is planar when its points' RMS distance from their best-fit plane is below this
#: share of its extent (a cut's ring, or a planar cap's put onto its plane: 1e-5; the borders of
#: a staircased base band after the pre-smoothing: 0.002-0.005)
RING_PLANAR_TOLERANCE = 0.0005
#: the tag whose area the ring bounds in its plane: its triangles along the ring face the
#: plane's normal within this angle (mean |cos|), and by 0.1 more than the other side's
RING_OWNER_ANGLE = 35.0
#: the input's ring must lie in that plane too: its RMS distance from it below this share of
#: the square root of the area it encloses (a cut's ring: 2e-6-5e-6; the borders of a
#: staircased base band, 0.006-0.011 after the pre-smoothing, wander over the steps and their
#: polygons are no measure of the band)
RING_INPUT_FLATNESS = 0.001
#: a point moves by at most this share of its shorter edge along the ring
RING_MAX_SHIFT = 0.15


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _arc_parameters(Q: np.ndarray, R: np.ndarray, cum: np.ndarray) -> np.ndarray:
    """Arc length along the closed polyline R (2D) of the point of R nearest each point of Q,
    by blocks of Q (k × n segment distances)."""
    A, D = R, np.roll(R, -1, axis=0) - R
    L2 = np.maximum((D * D).sum(1), 1e-300)
    out = np.empty(len(Q))
    step = max(1, 4_000_000 // max(len(R), 1))
    for s in range(0, len(Q), step):
        q = Q[s:s + step, None, :]
        t = np.clip(((q - A) * D).sum(2) / L2, 0.0, 1.0)
        d = ((A + t[..., None] * D - q) ** 2).sum(2)
        j = np.argmin(d, axis=1)
        out[s:s + step] = cum[j] + t[np.arange(len(j)), j] * np.sqrt(L2[j])
    return out


def _chord_deficits(Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Per edge i (Q_i -> Q_i+1) of the closed polyline Q: the signed area between it and the
    arc of R between the points of R nearest its ends, positive where the arc lies to the
    right of the edge (Q and R traversed the same way round).  2D."""
    seg = np.linalg.norm(np.roll(R, -1, axis=0) - R, axis=1)
    cum = np.r_[0.0, np.cumsum(seg)[:-1]]
    total = float(seg.sum())
    sp = _arc_parameters(Q, R, cum)
    a = sp
    b = np.roll(sp, -1)
    b = np.where(b < a, b + total, b)
    # R twice round, and the prefix sums of its shoelace terms
    R2 = np.vstack([R, R, R[:1]])
    cum2 = np.r_[cum, cum + total]
    C = np.r_[0.0, np.cumsum(_cross2(R2[:-1], R2[1:]))]
    j0 = np.searchsorted(cum2, a, side="right")
    j1 = np.searchsorted(cum2, b, side="left") - 1
    Qn = np.roll(Q, -1, axis=0)
    ok = (j1 >= j0) & (b - a < 0.5 * total)
    j0c, j1c = np.minimum(j0, len(R2) - 2), np.clip(j1, 0, len(R2) - 2)
    area = 0.5 * (_cross2(Q, R2[j0c]) + (C[j1c] - C[j0c]) + _cross2(R2[j1c], Qn) + _cross2(Qn, Q))
    return np.where(ok, area, 0.0)


def restore_ring_areas(V0: np.ndarray, F0: np.ndarray, FR0: np.ndarray, V: np.ndarray, F: np.ndarray,
                       FR: np.ndarray, fixed: np.ndarray | None = None,
                       keep_quality: float | None = None) -> tuple[np.ndarray, list]:
    """``V`` with the points of every planar border ring of a tag that lies in the ring's
    plane (a cap: its triangles along the ring face the plane, the other side's do not)
    moved across the ring in its plane, so that each chord of the ring encloses the area the
    input's ring (``V0``, ``F0``, ``FR0``: the same tag's border loop nearest it) has between
    its ends.  Each point moves by (D_left + D_right) / (L_left + L_right), D an edge's lost
    area and L its length, at most :data:`RING_MAX_SHIFT` of its shorter edge; ``fixed``
    points stay.  Returns the points and, per ring moved, (tag, points, area before, area
    after, the input ring's area, largest shift).  ``keep_quality``: a point does not move
    where that would take a triangle of its fan below this quality (or below the quality it
    had, when lower): the ring keeps that chord's loss there."""
    from .topology import boundary_loops, polygon_signed_area, triangle_normals, unique_sorted

    V = np.array(V, np.float64, copy=True)
    V0 = np.asarray(V0, np.float64)
    F, F0 = np.asarray(F, np.int64), np.asarray(F0, np.int64)
    FR, FR0 = np.asarray(FR), np.asarray(FR0)
    nrm = triangle_normals(V, F)
    align = np.cos(np.radians(RING_OWNER_ANGLE))
    moves: list = []            # (ring points, their steps) of the tags moved
    report = []
    for t in unique_sorted(FR):
        mine_tris = FR == t
        loops = boundary_loops(F[mine_tris])
        if not loops:
            continue
        in_loops = None            # the input's loops of the tag, once a ring of it qualifies
        tag_moves: list = []
        tag_report = []
        for loop in loops:
            # every border ring of the tag, or none (a band whose one ring moved and the other
            # not would be off by the chords of one)
            tag_report.append(None)
            if len(loop) < 3:
                break
            P = V[loop]
            c = P.mean(0)
            _, sv, vt = np.linalg.svd(P - c, full_matrices=False)
            u, pn = vt[0], vt[2]
            extent = float(np.ptp(P @ vt[0]) + np.ptp(P @ vt[1]))
            if not extent > 0 or sv[2] / np.sqrt(len(P)) > RING_PLANAR_TOLERANCE * extent:
                break
            at = np.zeros(len(V), bool)
            at[loop] = True
            near = at[F].any(1)
            mine, theirs = near & mine_tris, near & ~mine_tris
            if not mine.any():
                break
            c_mine = float(np.abs(nrm[mine] @ pn).mean())
            c_theirs = float(np.abs(nrm[theirs] @ pn).mean()) if theirs.any() else 1.0
            if not (c_mine > align and c_mine > c_theirs + 0.1):
                break
            # the plane's frame with the tag's normal as +z: the tag lies left of its border loop
            if float(nrm[mine].sum(0) @ pn) < 0:
                pn = -pn
            w = np.cross(pn, u)
            Q = np.c_[(P - c) @ u, (P - c) @ w]
            a_out = polygon_signed_area(Q)
            # the input ring: of the same tag's border loops about as far round (concentric rings:
            # a band's two borders), the one enclosing the most similar area, the same way round
            # (a hole's loops go the other way: both areas negative)
            best = None
            if in_loops is None:
                in_loops = boundary_loops(F0[FR0 == t])
            for l0 in in_loops:
                if len(l0) < 3 or np.linalg.norm(V0[l0].mean(0) - c) > 0.2 * extent:
                    continue
                R0 = np.c_[(V0[l0] - c) @ u, (V0[l0] - c) @ w]
                a0 = polygon_signed_area(R0)
                off = (V0[l0] - c) @ pn
                flat = float(np.sqrt(np.mean((off - off.mean()) ** 2))) <= RING_INPUT_FLATNESS * np.sqrt(abs(a0))
                if flat and a0 * a_out > 0 and 0.8 < a_out / a0 < 1.25:
                    gap = abs(np.log(a_out / a0))
                    if best is None or gap < best[0]:
                        best = (gap, R0, a0)
            if best is None:
                break
            _, R, a_in = best
            D = _chord_deficits(Q, R)
            L = np.linalg.norm(np.roll(Q, -1, 0) - Q, axis=1)
            Dl, Ll = np.roll(D, 1), np.roll(L, 1)
            limit = RING_MAX_SHIFT * np.minimum(L, Ll)
            shift = np.clip((D + Dl) / np.maximum(L + Ll, 1e-300), -limit, limit)
            tn = (np.roll(Q, -1, 0) - Q) / np.maximum(L, 1e-300)[:, None]
            tp = (Q - np.roll(Q, 1, 0)) / np.maximum(Ll, 1e-300)[:, None]
            tang = tn + tp
            right = np.c_[tang[:, 1], -tang[:, 0]]
            right /= np.maximum(np.linalg.norm(right, axis=1), 1e-300)[:, None]
            if fixed is not None:
                shift = np.where(np.asarray(fixed)[loop], 0.0, shift)
            step = shift[:, None] * (right[:, :1] * u + right[:, 1:] * w)
            tag_moves.append((loop, step))
            tag_report[-1] = (int(t), len(loop), float(a_out), polygon_signed_area(Q + shift[:, None] * right),
                              float(a_in), float(np.abs(shift).max()))
        if all(r is not None for r in tag_report):
            moves.extend(tag_moves)
            report.extend(tag_report)
    if moves:
        total = np.zeros_like(V)          # (a point on two rings moves by both)
        for loop, step in moves:
            np.add.at(total, loop, step)
        idx = unique_sorted(np.concatenate([loop for loop, _ in moves]))
        step = total[idx]
        if keep_quality is not None:
            from .quality import triangle_quality

            go = np.zeros(len(V), bool)
            go[idx] = True
            Ff = F[go[F].any(1)]             # the triangles at the ring points
            floor = np.minimum(triangle_quality(V, Ff), keep_quality)
            for _ in range(4):       # a point held back changes its neighbours' triangles: again
                W = V[Ff] + np.where(go[Ff][..., None], total[Ff], 0.0)   # the fan's corners, moved
                bad = triangle_quality(W.reshape(-1, 3), np.arange(3 * len(Ff)).reshape(-1, 3)) < floor - 1e-12
                if not bad.any():
                    break
                go[Ff[bad].ravel()] = False
            else:
                go[:] = False
            keep = go[idx]
            idx, step = idx[keep], step[keep]
        V[idx] += step
    return V, report
