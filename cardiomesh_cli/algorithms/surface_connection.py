"""The surface-connection algorithm (Fedele & Quarteroni, Section 2.1.1).

:func:`connect_rings` triangulates the gap between two closed rings with
exactly ``n1 + n2`` triangles: start at a point of ring 1 (fixed rule: the
point of ring 1 nearest to ring 2, lowest index on ties) and its closest point
on ring 2, then repeatedly add the triangle whose new connecting edge is the
shorter one, and close with the last triangle.

Orientation: both rings are given in the order of their own surface's
boundary (the surface on the left, as :func:`cardiomesh_cli.rings.extract_rings`
orders them).  The band's triangles are ``(P1, P2, P*)`` walking ring 1 forward
and ring 2 backward, which traverses every ring edge opposite to its surface:
the merged surface is consistently oriented.  When ring 2 runs the other way
round (its surface's normals disagree with ring 1's across the gap) the walk
follows ring 2 forward and :func:`surface_connection` flips surface 2.

:func:`surface_connection` merges surface 1, the band and surface 2 sharing the
ring vertices (no duplicate points).
"""

from __future__ import annotations

import numpy as np

from ..mesh import Surface

#: tags given to untagged inputs and to the band when none is asked for
DEFAULT_TAG_1 = 1
DEFAULT_TAG_2 = 2


def _newell(p: np.ndarray) -> np.ndarray:
    c = p.mean(0)
    n = np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(0)
    norm = np.linalg.norm(n)
    return n / norm if norm > 0 else n


def ring2_reversed(p1: np.ndarray, p2: np.ndarray, start1: int | None = None, start2: int | None = None) -> bool:
    """Whether ring 2 must be walked backward to run round the gap the same way as ring 1.

    Decided by the rings' Newell normals; when they are nearly perpendicular, by
    the paper's step 5 (the neighbour of P2⁰ nearest to P1*)."""
    n1, n2 = _newell(p1), _newell(p2)
    c = float(np.dot(n1, n2))
    if abs(c) > 0.1:
        # rings of two consistently oriented surfaces facing each other across the
        # gap run round it in opposite senses: walk ring 2 backward
        return c < 0
    if start1 is None or start2 is None:
        start1, start2 = _start(p1, p2)
    n1c, n2c = len(p1), len(p2)
    p1s = p1[(start1 + 1) % n1c]
    fwd = np.linalg.norm(p2[(start2 + 1) % n2c] - p1s)
    bwd = np.linalg.norm(p2[(start2 - 1) % n2c] - p1s)
    return bool(bwd <= fwd)


def _start(p1: np.ndarray, p2: np.ndarray) -> tuple[int, int]:
    """The ring-1 point nearest to ring 2 and its nearest ring-2 point (first indices on
    ties).  Rings have hundreds to a few thousand points: all pairs by blocks of numpy
    (importing scipy.spatial for a k-d tree cost 0.33 s of a 0.8 s command)."""
    p1 = np.asarray(p1, np.float64)
    p2 = np.asarray(p2, np.float64)
    best_d, best_i, best_j = np.inf, 0, 0
    step = max(1, 2_000_000 // max(len(p2), 1))
    q = [np.ascontiguousarray(p2[:, ax]) for ax in range(3)]
    for s0 in range(0, len(p1), step):  # blocks of ring 1 (one for rings under 2M/n2 points)
        block = p1[s0:s0 + step]
        # ((dx² + dy²) + dz²) axis by axis: the bits of the (n1, n2, 3) sum over its last
        # axis, without its (n1, n2, 3) temporaries (3x less memory traffic)
        d2 = np.subtract.outer(block[:, 0], q[0])
        d2 *= d2
        for ax in (1, 2):
            d = np.subtract.outer(block[:, ax], q[ax])
            d *= d
            d2 += d
        j = np.argmin(d2, axis=1)
        dj = d2[np.arange(len(block)), j]
        i = int(np.argmin(dj))
        if dj[i] < best_d:
            best_d, best_i, best_j = float(dj[i]), s0 + i, int(j[i])
    return best_i, best_j


def connect_rings(p1, p2, reverse2: bool | None = None) -> np.ndarray:
    """Band triangles ((n1+n2), 3) indexing into ``vstack([p1, p2])``.

    ``reverse2``: walk ring 2 backward (True: the rings come from two surfaces
    whose orientations agree across the gap, the usual case), forward (False)
    or decide from the geometry (None, see :func:`ring2_reversed`).
    """
    p1 = np.asarray(p1, np.float64).reshape(-1, 3)
    p2 = np.asarray(p2, np.float64).reshape(-1, 3)
    n1, n2 = len(p1), len(p2)
    if n1 < 3 or n2 < 3:
        raise ValueError(f"rings need at least 3 points (got {n1} and {n2})")
    s1, s2 = _start(p1, p2)
    if reverse2 is None:
        reverse2 = ring2_reversed(p1, p2, s1, s2)
    step2 = -1 if reverse2 else 1
    rows = []
    i1, i2 = s1, s2          # current P1, P2 (indices into p1, p2)
    c1 = c2 = 0              # advances done on each ring
    # the coordinates as Python floats: the same IEEE double arithmetic as numpy's
    # ((dx² + dy²) + dz²) of a 3-vector, at a tenth of the cost per step
    q1, q2 = p1.tolist(), p2.tolist()
    for _ in range(n1 + n2):  # loop over the band (one ring), not the mesh
        j1 = (i1 + 1) % n1
        j2 = (i2 + step2) % n2
        if c1 == n1:
            take1 = False
        elif c2 == n2:
            take1 = True
        else:
            # shorter connecting edge: |P1* P2| against |P2* P1|
            a, b = q1[j1], q2[i2]
            x, y, z = a[0] - b[0], a[1] - b[1], a[2] - b[2]
            d1 = x * x + y * y + z * z
            a, b = q2[j2], q1[i1]
            x, y, z = a[0] - b[0], a[1] - b[1], a[2] - b[2]
            d2 = x * x + y * y + z * z
            take1 = d1 < d2
        if take1:
            rows.append((i1, n1 + i2, j1))
            i1, c1 = j1, c1 + 1
        else:
            rows.append((i1, n1 + i2, n1 + j2))
            i2, c2 = j2, c2 + 1
    return np.array(rows, np.int64).reshape(-1, 3)


def _merge_arrays(d1: dict, d2: dict, n1: int, n2: int, nband: int = 0) -> dict:
    """Arrays present in both (same trailing shape) concatenated; band rows zero."""
    out = {}
    for k in d1:
        if k in d2 and k.lower() not in ("normals",):
            a, b = np.asarray(d1[k]), np.asarray(d2[k])
            if a.shape[1:] == b.shape[1:] and len(a) == n1 and len(b) == n2:
                parts = [a, np.zeros((nband,) + a.shape[1:], a.dtype), b] if nband else [a, b]
                out[k] = np.concatenate(parts)
    return out


def surface_connection(s1: Surface, ring1, s2: Surface, ring2, band_tag: int | None = None,
                       flipped: list | None = None) -> Surface:
    """Σ = Σ1 ∪ band ∪ Σ2 connecting ``ring1`` of ``s1`` to ``ring2`` of ``s2``.

    ``ring1``/``ring2`` are :class:`~cardiomesh_cli.rings.Ring` objects (or
    ordered vertex-id arrays) of the two surfaces.  Untagged inputs get tag 1
    (s1) and 2 (s2); the band gets ``band_tag`` (default: one more than the
    largest tag).  When s2's orientation disagrees with s1's across the gap, s2
    is flipped (and ``flipped`` gets a note) so that the result is consistently
    oriented.  The result's ``cell_data['band']`` is not set; its band
    triangles are the ``s1.n_cells .. s1.n_cells + n1 + n2 - 1`` cells.
    """
    v1 = np.asarray(getattr(ring1, "vertices", ring1), np.int64)
    v2 = np.asarray(getattr(ring2, "vertices", ring2), np.int64)
    p1, p2 = s1.points[v1], s2.points[v2]
    rev = ring2_reversed(p1, p2)
    t2 = s2.triangles
    if not rev:
        # s2 is oriented against s1 across the gap: flip s2 and its ring order
        t2 = t2[:, [0, 2, 1]]
        v2 = v2[::-1].copy()
        p2 = p2[::-1]
        if flipped is not None:
            flipped.append("surface 2 flipped to agree with surface 1's orientation")
    band = connect_rings(p1, p2, reverse2=True)
    n1p = s1.n_points
    # map band indices to merged point ids
    ids = np.concatenate([v1, n1p + v2])
    band_tris = ids[band]
    tags1 = s1.with_tags_or(DEFAULT_TAG_1)
    tags2 = s2.with_tags_or(DEFAULT_TAG_2)
    if band_tag is None:
        band_tag = int(max(tags1.max(initial=0), tags2.max(initial=0))) + 1
    points = np.vstack([s1.points, s2.points])
    tris = np.vstack([s1.triangles, band_tris, t2 + n1p])
    tags = np.concatenate([tags1, np.full(len(band_tris), band_tag, np.int32), tags2]).astype(np.int32)
    point_data = _merge_arrays(s1.point_data, s2.point_data, s1.n_points, s2.n_points)
    cell_data = _merge_arrays(s1.cell_data, s2.cell_data, s1.n_cells, s2.n_cells, len(band_tris))
    out = Surface(points, tris, tags, point_data, cell_data, {}, s1.tags_source or s2.tags_source)
    return compact_unused(out)


def compact_unused(s: Surface) -> Surface:
    """Drop points no triangle uses (keeps order of the rest)."""
    used = np.zeros(s.n_points, bool)
    used[s.triangles.ravel()] = True
    if used.all():
        return s
    remap = np.cumsum(used) - 1
    return Surface(s.points[used], remap[s.triangles], s.tags,
                   {k: v[used] for k, v in s.point_data.items()}, dict(s.cell_data),
                   dict(s.field_data), s.tags_source)


def ring_mean_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric mean distance between two rings (mean of both one-sided means
    of vertex-to-polyline distances)."""
    from ..kernels.distance import point_ring_distance

    d1 = point_ring_distance(a, b)[0].mean()
    d2 = point_ring_distance(b, a)[0].mean()
    return float(0.5 * (d1 + d2))


def select_ring_pair(rings1: list, rings2: list, sel1: str | None, sel2: str | None,
                     of1: str = "s1", of2: str = "s2", what1: str = "ring1", what2: str = "ring2"):
    """The two rings to connect: each by its selector (label, near:X,Y,Z, tag:T),
    and for ``auto``/None the ring (or pair) with the smallest mean distance.
    ``of1``/``of2`` and ``what1``/``what2`` are the caller's parameters holding the
    surfaces and the selectors: errors name them."""
    from ..errors import InputError
    from ..kernels.rings import select_ring

    if not rings1:
        raise InputError(f"no boundary ring (the surface is closed): nothing to connect for `{what1}`",
                         param=(what1, of1))
    if not rings2:
        raise InputError(f"no boundary ring (the surface is closed): nothing to connect for `{what2}`",
                         param=(what2, of2))
    auto1 = sel1 is None or str(sel1).strip().lower() == "auto"
    auto2 = sel2 is None or str(sel2).strip().lower() == "auto"
    r1 = None if auto1 else select_ring(rings1, sel1, of1, what1)
    r2 = None if auto2 else select_ring(rings2, sel2, of2, what2)
    cand1 = [r1] if r1 is not None else rings1
    cand2 = [r2] if r2 is not None else rings2
    if len(cand1) == 1 and len(cand2) == 1:
        return cand1[0], cand2[0]
    best = None
    for a in cand1:  # loop over ring pairs (few)
        for b in cand2:
            d = ring_mean_distance(a.points, b.points)
            if best is None or d < best[0] - 1e-12:
                best = (d, a, b)
    return best[1], best[2]


def pair_rings(rings1: list, rings2: list) -> list[tuple[int, int, float]]:
    """Pair every ring of surface 1 with its nearest ring of surface 2 (mean
    distance; greedy on the sorted cost matrix, each ring used once)."""
    from ..errors import MeshError

    if len(rings1) != len(rings2):
        raise MeshError(f"{len(rings1)} boundary rings on surface 1 but {len(rings2)} on surface 2: "
                        "every ring needs a partner to connect to")
    cost = np.array([[ring_mean_distance(a.points, b.points) for b in rings2] for a in rings1])
    pairs = []
    used1, used2 = set(), set()
    for flat in np.argsort(cost, axis=None, kind="stable"):
        i, j = divmod(int(flat), len(rings2))
        if i in used1 or j in used2:
            continue
        pairs.append((i, j, float(cost[i, j])))
        used1.add(i)
        used2.add(j)
    return sorted(pairs)


def connect_ring_pairs(s1: Surface, rings1: list, s2: Surface, rings2: list, pairs, band_tags,
                       flipped: list | None = None) -> Surface:
    """Σ1 ∪ bands ∪ Σ2 for several ring pairs at once (ring points shared).

    ``pairs``: (i, j) indices into rings1/rings2; ``band_tags``: one tag per pair.
    s2 is flipped when its orientation disagrees with s1's across every gap."""
    from ..errors import MeshError

    v1s = [np.asarray(rings1[i].vertices, np.int64) for i, j, *_ in pairs]
    v2s = [np.asarray(rings2[j].vertices, np.int64) for i, j, *_ in pairs]
    rev = [ring2_reversed(s1.points[a], s2.points[b]) for a, b in zip(v1s, v2s)]
    t2 = s2.triangles
    if not any(rev):
        t2 = t2[:, [0, 2, 1]]
        v2s = [b[::-1].copy() for b in v2s]
        if flipped is not None:
            flipped.append("surface 2 flipped to agree with surface 1's orientation")
    elif not all(rev):
        raise MeshError("the rings to connect disagree on the orientation of surface 2 "
                        "(it is oriented with surface 1 across one gap and against it across another)")
    n1p = s1.n_points
    bands, btags = [], []
    for a, b, t in zip(v1s, v2s, band_tags):  # loop over ring pairs (few)
        band = connect_rings(s1.points[a], s2.points[b], reverse2=True)
        ids = np.concatenate([a, n1p + b])
        bands.append(ids[band])
        btags.append(np.full(len(band), int(t), np.int32))
    tags1 = s1.with_tags_or(DEFAULT_TAG_1)
    tags2 = s2.with_tags_or(DEFAULT_TAG_2)
    band_tris = np.vstack(bands) if bands else np.zeros((0, 3), np.int64)
    band_tag_arr = np.concatenate(btags) if btags else np.zeros(0, np.int32)
    points = np.vstack([s1.points, s2.points])
    tris = np.vstack([s1.triangles, band_tris, t2 + n1p])
    tags = np.concatenate([tags1, band_tag_arr, tags2]).astype(np.int32)
    point_data = _merge_arrays(s1.point_data, s2.point_data, s1.n_points, s2.n_points)
    cell_data = _merge_arrays(s1.cell_data, s2.cell_data, s1.n_cells, s2.n_cells, len(band_tris))
    return compact_unused(Surface(points, tris, tags, point_data, cell_data, {}, s1.tags_source or s2.tags_source))


def regularise_ring(s: Surface, ring, which: str = "surface", notes: list | None = None):
    """``(surface, ring)``: a jagged ring (a voxel staircase, see
    :mod:`cardiomesh_cli.kernels.ring_trim`) replaced by the smooth level curve just
    inside it, the surface cut exactly along it; a smooth ring and its surface are
    returned unchanged (the same objects).  ``which`` names the surface in the note."""
    from ..kernels.ring_trim import trim_ring
    from ..kernels.rings import extract_rings

    out, fit, trimmed = trim_ring(s, ring.vertices)
    if not trimmed:
        return s, ring
    rings = extract_rings(out)
    new = min(rings, key=lambda r: float(np.linalg.norm(r.centroid - ring.centroid)))
    new.label = ring.label
    if notes is not None:
        notes.append(f"ring {ring.label} of {which} is jagged ({fit.jaggedness:.2g} off a smooth curve, median edge "
                     f"{fit.median_edge:.2g}): the surface is trimmed along the smooth curve inside it "
                     f"({ring.n_points} -> {new.n_points} ring points)")
    return out, new


def connect_surfaces(s1, s2, ring1: str | None = None, ring2: str | None = None, tag: int | None = None,
                     notes: list | None = None, regularise: bool = True):
    """Connect a boundary ring of ``s1`` to one of ``s2``; return (surface, ring1, ring2).

    ``regularise``: a jagged ring (a segmentation's voxel staircase) is first replaced
    by the smooth level curve just inside it (:func:`regularise_ring`), so that the
    band, built by the §2.1.1 rule between the two rings, does not fold over itself
    or the rims; smooth rings are used as they are.
    Errors about an input name it as parameter ``s1`` or ``s2``."""
    from ..kernels.rings import extract_rings

    from ..validate import SurfaceFacts

    # the edge tables the input checks built (found by digest while the inputs are alive)
    f1, f2 = SurfaceFacts.of(s1), SurfaceFacts.of(s2)
    r1, r2 = select_ring_pair(extract_rings(s1, info=f1.edges), extract_rings(s2, info=f2.edges), ring1, ring2)
    o1, o2 = s1, s2
    if regularise:
        s1, r1 = regularise_ring(s1, r1, "surface 1", notes)
        s2, r2 = regularise_ring(s2, r2, "surface 2", notes)
    out = surface_connection(s1, r1, s2, r2, band_tag=tag, flipped=notes)
    fo = limit_result_check(out, new_triangles(o1, s1), new_triangles(o2, s2))
    if s1 is o1 and s2 is o2:
        seed_result_facts(fo, f1, f2)
    return out, r1, r2


def seed_result_facts(fo, f1, f2) -> None:
    """The facts (``fo``: its ``SurfaceFacts``) of the connected surface that follow from
    its inputs' (``f1``, ``f2``:
    their ``SurfaceFacts``, with the edge tables and areas their checks computed), so
    that its check does not compute them again over the whole surface (at 1M triangles
    0.1 s of the command), only where the band is.  Only when ``out`` is, row for row,
    surface 1's triangles, the band, and surface 2's triangles (as they are or all
    flipped) shifted past surface 1's points, with both inputs' points (checked here):

    * the areas: each triangle's own arithmetic on the same coordinates (a flipped
      triangle's cross product is negated exactly: the same norm), the band's computed;
    * watertight: the inputs' edges are in at most two triangles, consistently; then
      ``out`` is watertight exactly when the inputs' boundary half-edges and the band's
      pair up (every edge twice, once each way) and no band edge is an interior edge
      of an input: an interior edge keeps its two triangles, and the others are those
      half-edges' edges (the inputs share no point in ``out``)."""
    from ..kernels import topology

    out, s1, s2 = fo.s, f1.s, f2.s
    n1, n2, p1 = s1.n_cells, s2.n_cells, s1.n_points
    nb = out.n_cells - n1 - n2
    if nb <= 0 or out.n_points != p1 + s2.n_points:
        return
    T = out.triangles
    if not (np.array_equal(T[:n1], s1.triangles) and np.array_equal(out.points[:p1], s1.points)
            and np.array_equal(out.points[p1:], s2.points)):
        return
    t2 = T[n1 + nb:] - p1
    if np.array_equal(t2, s2.triangles):
        flipped = False
    elif np.array_equal(t2, s2.triangles[:, [0, 2, 1]]):
        flipped = True
    else:
        return
    band = T[n1:n1 + nb]
    a1, a2 = f1._cache.get("areas"), f2._cache.get("areas")
    if a1 is not None and a2 is not None and "areas" not in fo._cache:
        with np.errstate(invalid="ignore"):
            ab = topology.triangle_areas(out.points, band)
        fo._cache["areas"] = np.concatenate([a1, ab, a2])
    e1, e2 = f1._cache.get("edges"), f2._cache.get("edges")
    if e1 is None or e2 is None or "watertight" in fo._cache:
        return
    if any(len(e.counts) == 0 or e.counts.max() > 2 or e.inconsistent.any() for e in (e1, e2)):
        return
    hb = np.stack([band, np.roll(band, -1, axis=1)], 2).reshape(-1, 2)
    b2 = topology.boundary_halfedges(s2.triangles, e2)
    if flipped:
        b2 = b2[:, ::-1]
    n = out.n_points
    h = np.concatenate([topology.boundary_halfedges(s1.triangles, e1), b2 + p1, hb]).astype(np.int64, copy=False)
    ok = topology.halfedges_pair_up(h[:, 0], h[:, 1], n)
    if ok:
        for e, lo, hi in ((e1, 0, p1), (e2, p1, n)):   # band edges on an input's interior edges
            on = hb[((hb >= lo) & (hb < hi)).all(1)] - lo
            if not len(on):
                continue
            m = hi - lo
            inner = e.edges[e.counts == 2]
            keys = inner[:, 0] * m + inner[:, 1]          # sorted: the table is in key order
            q = np.minimum(on[:, 0], on[:, 1]) * m + np.maximum(on[:, 0], on[:, 1])
            i = np.minimum(np.searchsorted(keys, q), max(len(keys) - 1, 0))
            if len(keys) and (keys[i] == q).any():
                ok = False
    fo._cache["watertight"] = ok


def new_triangles(before: Surface, after: Surface) -> np.ndarray:
    """(after.n_cells,) bool: the triangles of ``after`` (``before`` trimmed along a
    ring, :func:`regularise_ring`) that are not a triangle of ``before`` at the same
    coordinates (the cut's pieces, and the triangles round a point the cut snapped);
    all False when ``after`` is ``before``."""
    if after is before:
        return np.zeros(after.n_cells, bool)

    def rows(x: Surface) -> np.ndarray:
        c = np.ascontiguousarray(np.asarray(x.points, np.float64)[np.asarray(x.triangles)].reshape(len(x.triangles), 9))
        return c.view(np.dtype((np.void, 72))).ravel()

    return ~np.isin(rows(after), rows(before))


def limit_result_check(out: Surface, new1: np.ndarray, new2: np.ndarray):
    """The result's self-intersection test made proportional to what the connection can
    break (``SurfaceFacts.limit_self_intersections``): the band's triangles (and the
    trimmed ones, ``new1``/``new2``) against everything, and surface 1 against surface 2
    (two inputs can cross: that test stays, on the grid cells both touch); a crossing
    inside one input is that input's.  ``out``: :func:`surface_connection`'s result
    (surface 1's triangles, the band, surface 2's, in that order).  Returns the facts."""
    from ..validate import SurfaceFacts

    n1, n2 = len(new1), len(new2)
    groups = np.full(out.n_cells, 3, np.uint8)
    groups[:n1] = np.where(new1, 3, 1)
    groups[out.n_cells - n2:] = np.where(new2, 3, 2)
    return SurfaceFacts.of(out).limit_self_intersections(groups)



__all__ = ["connect_rings", "surface_connection", "seed_result_facts", "regularise_ring", "ring2_reversed", "compact_unused",
           "pair_rings", "connect_ring_pairs",
           "ring_mean_distance", "select_ring_pair",
           "DEFAULT_TAG_1", "DEFAULT_TAG_2"]
