"""Triangle–triangle intersection queries, vectorised with a uniform grid.

open3d's ``is_self_intersecting`` is quadratic (40 s at 180k triangles here);
this broad phase (grid of triangle bounding boxes) plus a vectorised exact
narrow phase (segment–triangle tests both ways) is near-linear.

Pairs of triangles sharing a vertex are treated as neighbours and not tested
(an intersection that also shares a vertex is not detected); coplanar overlaps
are not detected either.
"""

from __future__ import annotations

import numpy as np

from .topology import (column_max as _column_max, column_min as _column_min, corner_normals, sort_with_order,
                       unique_sorted)


#: ``groups``: which pairs a query asks about.  Every triangle has a group 1, 2 or 3 and a
#: pair is tested when the OR of its two groups is 3: all pairs when every triangle is in
#: group 3 (the whole-surface test), only pairs with a triangle of group 3 ("changed") when
#: the rest are in group 1, and also the pairs across groups 1 and 2 (two inputs joined by a
#: new band in group 3) -- never the pairs inside group 1 or inside group 2
ALL_PAIRS = 3

#: a dense (one byte per grid cell) map of the cells a grouped query keeps, up to this many
#: cells; a larger grid uses sorted cell keys
DENSE_CELLS = 1 << 26


def _grid_candidates(lo: np.ndarray, hi: np.ndarray, cell: float, origin: np.ndarray,
                     tris: np.ndarray | None = None, groups: np.ndarray | None = None,
                     points: np.ndarray | None = None):
    """Candidate pairs (i < j) of boxes that share a grid cell and overlap (with
    ``groups``, only the pairs whose groups OR to 3, see :data:`ALL_PAIRS`).

    With ``tris`` given, pairs of triangles sharing a vertex are dropped too.
    """
    return _cell_pairs(_grid_entries(lo, hi, cell, origin, groups, tris, points), tris)


def _cells_asked(key: np.ndarray, g: np.ndarray, n_cells: int) -> np.ndarray:
    """(entries,) bool: the entry's cell holds a pair the groups ask about (an entry of
    group 3, or entries of both groups 1 and 2)."""
    if n_cells <= max(DENSE_CELLS, 4 * len(key)):
        has = np.zeros(n_cells, np.uint8)
        has[key[(g & 1) > 0]] = 1
        has[key[(g & 2) > 0]] |= 2
        return np.take(has, key) == 3
    k1 = unique_sorted(key[(g & 1) > 0])
    k2 = unique_sorted(key[(g & 2) > 0])
    both = np.intersect1d(k1, k2, assume_unique=True)
    i = np.searchsorted(both, key)
    i[i == len(both)] = 0
    return (both[i] == key) if len(both) else np.zeros(len(key), bool)


def _boxes_asked(lo: np.ndarray, hi: np.ndarray, g: np.ndarray, cell: float) -> np.ndarray:
    """(m,) bool: boxes that can overlap the box of a triangle they are asked to be
    tested against (a group-1 box near the boxes with bit 2, a group-2 box near those
    with bit 1, every group-3 box): a box beyond the bounding box of all its possible
    partners (one cell of margin) is not entered in the grid at all."""
    keep = g == ALL_PAIRS
    for mine, bit in ((1, 2), (2, 1)):
        sel = np.flatnonzero(g == mine)
        other = (g & bit) > 0
        if len(sel) == 0 or not other.any():
            continue
        ok = np.ones(len(sel), bool)
        for ax in range(3):                                # per axis: no (m, 3) copies
            blo = lo[:, ax].min(where=other, initial=np.inf) - cell
            bhi = hi[:, ax].max(where=other, initial=-np.inf) + cell
            ok &= (np.take(lo[:, ax], sel) <= bhi) & (np.take(hi[:, ax], sel) >= blo)
        keep[sel] = ok
    return keep


def _grid_entries(lo: np.ndarray, hi: np.ndarray, cell: float, origin: np.ndarray,
                  groups: np.ndarray | None = None, tris: np.ndarray | None = None,
                  points: np.ndarray | None = None, xcells: tuple[int, int] | None = None) -> dict:
    """The grid of :func:`_grid_candidates`: one entry per (box, cell it touches),
    sorted by cell (``starts``/``sizes`` per non-empty cell), with the per-entry data
    the pair tests read.

    Every box is entered in each grid cell it touches; the entries are sorted by
    cell and the per-entry data (box, "starts in this cell" bits, group bits, the
    triangle's vertex ids when ``tris`` is given) gathered into that order once, so
    the pair tests read neighbouring memory.  A pair of overlapping boxes shares every
    cell its overlap box touches: it is kept only in the cell holding the overlap's
    lower corner — on each axis, the larger of the two boxes' lower cells — so each
    pair is met once and no sort of the (tens of millions of) raw pairs is needed.
    That test is one OR of two bytes, done first (it removes about a third of the raw
    pairs of a surface mesh); the groups ride in the same byte.

    ``groups`` (see :data:`ALL_PAIRS`): the entries in cells where no asked pair can
    be met (only group-1 boxes, say: the part of a surface an operation did not move)
    are dropped before the sort, so a query about a few changed triangles costs in
    proportion to their neighbourhood.

    A box spanning more than 2 cells on some axis (a long or large triangle: a band
    across a gap, a cap) is entered, with ``points`` and ``tris`` given, only in the
    cells its triangle's plane passes through (conservatively), and in each with all
    three "starts here" bits: two crossing triangles share the cell of a crossing
    point, which this keeps, but not necessarily the overlap's lower-corner cell, so
    such a pair is kept in every cell it is met in and :func:`_cell_pairs` (and the
    split over cores) removes the repeats.

    ``xcells``: (first, end) x index of the cells kept (a slab of the split over cores:
    the entries in other cells are dropped before the sort).
    """
    ilo = np.floor((lo - origin) / cell).astype(np.int64)
    ihi = np.floor((hi - origin) / cell).astype(np.int64)
    span = ihi - ilo + 1
    dims = _column_max(ihi) + 2
    # entries: (box, cell) for every cell of every box; boxes spanning ≤ 2 cells per
    # axis (nearly all) by 8 offset masks, the rest by the general enumeration
    sx_, sy_, sz_ = (np.ascontiguousarray(span[:, ax]) for ax in range(3))
    lx, ly, lz = (np.ascontiguousarray(ilo[:, ax]) for ax in range(3))
    small = (sx_ <= 2) & (sy_ <= 2) & (sz_ <= 2)
    asked = None if groups is None else _boxes_asked(lo, hi, np.asarray(groups, np.uint8), cell)
    if asked is not None:
        big_all = ~small
        small &= asked
    wide = (sx_ == 2, sy_ == 2, sz_ == 2)
    # per box and axis its quantized box in its first and in its second cell on that axis
    # (:func:`_box_quanta`); None with non-finite boxes
    qrel = _box_quanta(lo, hi, ilo, origin, cell)
    qcell = None if qrel is None else [[_packed_quanta(qrel, ax, d) for d in (0, 1)] for ax in range(3)]
    # per entry: its box, its cell (x, y, z), its "starts in this cell" bits (bit ax: the
    # cell is the box's first on axis ax: constant over an offset mask) and quantized box
    own, cx, cy, cz, starts_here, qb = [], [], [], [], [], []
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                sel = small
                for ax, dd in enumerate((dx, dy, dz)):
                    if dd:
                        sel = sel & wide[ax]
                sel = np.flatnonzero(sel)
                own.append(sel)
                cx.append(np.take(lx, sel) + dx)
                cy.append(np.take(ly, sel) + dy)
                cz.append(np.take(lz, sel) + dz)
                starts_here.append(np.full(len(sel), (dx == 0) | (dy == 0) << 1 | (dz == 0) << 2, np.uint8))
                if qcell is not None:
                    q = np.take(qcell[0][dx], sel)
                    q |= np.take(qcell[1][dy], sel)
                    q |= np.take(qcell[2][dz], sel)
                    qb.append(q)
    big = np.flatnonzero(~small if asked is None else big_all & asked)
    if len(big):
        count = span[big].prod(1)
        o = np.repeat(big, count)
        local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        sx, sy = span[o, 0], span[o, 1]
        bx = ilo[o, 0] + local % sx
        by = ilo[o, 1] + (local // sx) % sy
        bz = ilo[o, 2] + local // (sx * sy)
        del local, sx, sy
        all_cells = points is not None and tris is not None
        if all_cells:
            keep = _plane_meets_cells(points, tris, big, o, (bx, by, bz), cell, origin)
            o, bx, by, bz = o[keep], bx[keep], by[keep], bz[keep]
        own.append(o)
        cx.append(bx)
        cy.append(by)
        cz.append(bz)
        d = [b - ilo[o, ax] for ax, b in enumerate((bx, by, bz))]     # cells after the box's first
        # met in every cell with points and triangles (repeats removed), else as the others
        starts_here.append(np.full(len(o), 7, np.uint8) if all_cells else
                           ((d[0] == 0) | (d[1] == 0) << 1 | (d[2] == 0) << 2).astype(np.uint8))
        if qcell is not None:
            qb.append(_big_quanta(qrel, o, d))
    owner = np.concatenate(own)
    ex = np.concatenate(cx)
    key = (ex * dims[1] + np.concatenate(cy)) * dims[2] + np.concatenate(cz)
    fl = np.concatenate(starts_here)
    qbox = np.concatenate(qb) if qcell is not None else None
    del own, cx, cy, cz, starts_here, qb
    if xcells is not None:
        keep = (ex >= xcells[0]) & (ex < xcells[1])
        owner, key, fl = owner[keep], key[keep], fl[keep]
        if qbox is not None:
            qbox = qbox[keep]
    del ex
    gbits = None
    if groups is not None:
        g = np.asarray(groups, np.uint8)
        if (g != ALL_PAIRS).any():
            ge = np.take(g, owner)
            keep = _cells_asked(key, ge, int(dims.prod()))
            owner, key, ge, fl = owner[keep], key[keep], ge[keep], fl[keep]
            if qbox is not None:
                qbox = qbox[keep]
            gbits = ge
    key, order = sort_with_order(key)
    owner = np.take(owner, order)
    # bits 0-2: the box starts in this cell on axis 0, 1, 2.  Both boxes of a pair met in
    # this cell start in it or before, so the cell holds the overlap's lower corner
    # exactly when, on every axis, one of them starts here; bits 3-4: the box's group.
    # A pair is kept when (flags_i | flags_j) == PAIR_FLAGS
    flags = np.take(fl, order)
    flags |= np.uint8(ALL_PAIRS << 3) if gbits is None else (np.take(gbits, order) << 3).astype(np.uint8)
    if qbox is not None:
        qbox = np.take(qbox, order)
        qbox |= flags.astype(np.uint64) << _QFLAG_SHIFT     # the flags ride in the same word
    del order, fl, gbits
    first = np.empty(len(key), bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    sizes = np.diff(np.append(starts, len(key)))
    # the vertex ids packed per triangle, then gathered once per entry (the entries'
    # separate id columns only when they do not fit in the packing)
    ev = vpack = None
    if tris is not None:
        tcols = [np.ascontiguousarray(tris[:, p]) for p in range(3)]
        tpack = _packed_ids(tcols)
        if tpack is None:
            ev = [np.take(x, owner) for x in tcols]
        else:
            vpack = np.take(tpack, owner)
    return {"owner": owner, "starts": starts, "sizes": sizes, "flags": flags,
            "lo": [np.ascontiguousarray(lo[:, ax]) for ax in range(3)],
            "hi": [np.ascontiguousarray(hi[:, ax]) for ax in range(3)],
            "m": np.int64(len(lo)), "ev": ev, "qbox": qbox, "vpack": vpack}


#: :func:`_box_quanta`: 8 bits per axis, in fields of 9 (a guard bit above each)
QBOX_MAX = 255
_QFIELD = 9
_QGUARD = np.uint64(sum(256 << (_QFIELD * ax) for ax in range(3)))
#: the lower ends' fields (bits 0-26); bits 27-31 hold the entry's flags (:data:`PAIR_FLAGS`)
_QLOW = np.uint64((1 << 27) - 1)
_QFLAG_SHIFT = np.uint64(27)


def _box_quanta(lo: np.ndarray, hi: np.ndarray, ilo: np.ndarray, origin, cell: float):
    """Per box and axis, its ends on a fixed-point scale of 255 steps per grid cell,
    counted from the start of the box's own lower cell ``ilo``: (3 lower, 3 upper)
    int64 columns, the lower ends rounded down, the upper ones up.  The map x ->
    ⌊(x − origin) × 255 / cell⌋ (⌈⌉ for the upper ends) is one non-decreasing map of the
    whole grid (each rounding step is monotone), so in a given cell c the entry's ends
    minus 255 c, clipped to [0, 255] (:func:`_packed_quanta`), are one non-decreasing map
    for both entries of a pair: two boxes that overlap in the cell overlap quantized.
    None with non-finite boxes."""
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return None
    scale = QBOX_MAX / cell
    out = []
    for src, rnd in ((lo, np.floor), (hi, np.ceil)):
        for ax in range(3):
            q = src[:, ax] - origin[ax]
            q *= scale
            rnd(q, out=q)
            q -= ilo[:, ax] * float(QBOX_MAX)   # (within rounding of [0, 255 × span])
            out.append(q.astype(np.int64))
    return out


def _field(q: np.ndarray, ax: int, guard: int) -> np.ndarray:
    """Quanta relative to the entry's cell (any integer) as axis ``ax``'s packed field:
    clipped to the cell, the guard bit added (upper ends), shifted into place."""
    q = np.clip(q, 0, QBOX_MAX)
    if guard:
        q += guard
    v = q.astype(np.uint64)
    v <<= np.uint64(_QFIELD * ax)
    return v


def _packed_quanta(qrel, ax: int, d: int) -> np.ndarray:
    """(m,) uint64: axis ``ax``'s lower and upper fields of each box's quantized box
    (:func:`_box_quanta`) in the cell ``d`` after its first on that axis (0 or 1)."""
    v = _field(qrel[3 + ax] - d * QBOX_MAX, ax, 256)
    v <<= np.uint64(32)
    v |= _field(qrel[ax] - d * QBOX_MAX, ax, 0)
    return v


def _big_quanta(qrel, o: np.ndarray, d) -> np.ndarray:
    """(entries,) uint64: the quantized boxes of the entries of boxes ``o`` (one each),
    ``d[ax]`` cells after the box's first on axis ``ax``."""
    lo = np.zeros(len(o), np.uint64)
    hi = np.zeros(len(o), np.uint64)
    for ax in range(3):
        hi |= _field(np.take(qrel[3 + ax], o) - d[ax] * QBOX_MAX, ax, 256)
        lo |= _field(np.take(qrel[ax], o) - d[ax] * QBOX_MAX, ax, 0)
    hi <<= np.uint64(32)
    hi |= lo
    return hi


def _quantized_overlap(wi: np.ndarray, wj: np.ndarray) -> np.ndarray:
    """The quantized boxes overlap on every axis: per 9-bit field, (hi + 256) − lo keeps
    its guard bit iff hi ≥ lo (no borrow crosses a field), both ways."""
    a = wj >> np.uint64(32)
    a -= wi & _QLOW
    b = wi >> np.uint64(32)
    b -= wj & _QLOW
    a &= b
    a &= _QGUARD
    return a == _QGUARD


#: vertex ids packed 21 bits each (ids < 2**21) for :func:`_share_vertex`
_ID_BITS = 21
_ID_MASK = np.uint64((1 << _ID_BITS) - 1)
_ID_MASK2 = np.uint64((1 << 2 * _ID_BITS) - 1)
_ID_LOW = np.uint64(1 | 1 << _ID_BITS | 1 << 2 * _ID_BITS)
_ID_HIGH = np.uint64(1 << (_ID_BITS - 1) | 1 << (2 * _ID_BITS - 1) | 1 << (3 * _ID_BITS - 1))


def _packed_ids(ev) -> np.ndarray | None:
    """(entries,) uint64: the entry's three vertex ids, 21 bits each (None when an id
    does not fit)."""
    if ev is None or not len(ev[0]) or max(int(x.max()) for x in ev) >= 1 << _ID_BITS or min(int(x.min()) for x in ev) < 0:
        return None
    v = ev[2].astype(np.uint64)
    v <<= np.uint64(_ID_BITS)
    v |= ev[1].astype(np.uint64)
    v <<= np.uint64(_ID_BITS)
    v |= ev[0].astype(np.uint64)
    return v


def _share_vertex(vi: np.ndarray, vj: np.ndarray) -> np.ndarray:
    """Pairs of packed id triples with an id in common: for each rotation of ``vj``'s
    fields, whether ``vi ^ rotation`` has a zero field ((x − low) & ~x & high, exact)."""
    out = np.zeros(len(vi), bool)
    for r in range(3):
        if r == 0:
            x = vj.copy()
        elif r == 1:
            x = vj >> np.uint64(_ID_BITS)
            x |= (vj & _ID_MASK) << np.uint64(2 * _ID_BITS)
        else:
            x = vj >> np.uint64(2 * _ID_BITS)
            x |= (vj & _ID_MASK2) << np.uint64(_ID_BITS)
        x ^= vi
        y = x - _ID_LOW
        np.invert(x, out=x)
        y &= x
        y &= _ID_HIGH
        out |= y != 0
    return out


def _plane_meets_cells(P, T, big, o, cells, cell: float, origin) -> np.ndarray:
    """(entries,) bool: the plane of triangle ``o`` (one of ``big``) passes through the
    grid cell ``cells`` (x, y, z indices), with a margin: |n·(centre − a)| ≤ ½ cell ·
    |n|₁ (the box's support in the direction n) plus rounding.  A degenerate triangle
    (n = 0) meets every cell."""
    tb = np.asarray(T)[big]
    a, b, c = (_rows(np.asarray(P, np.float64), tb[:, k]) for k in range(3))
    n = np.cross(b - a, c - a)
    n1 = np.abs(n).sum(1)
    pos = np.searchsorted(big, o)                       # o's row in big (big is sorted)
    dist = np.zeros(len(o))
    scale = np.zeros(len(o))
    for ax in range(3):
        centre = origin[ax] + (cells[ax] + 0.5) * cell
        d = centre - a[pos, ax]
        dist += n[pos, ax] * d
        scale += np.abs(centre) + np.abs(a[pos, ax])
    ns = n1[pos]
    return np.abs(dist) <= ns * (0.5 * cell * (1 + 1e-6) + 1e-12 * scale)


#: (flags_i | flags_j) of a pair to test: met in the cell of its overlap's lower corner
#: (bits 0-2) and asked by the groups (bits 3-4)
PAIR_FLAGS = 7 | (ALL_PAIRS << 3)
_QFLAGS = np.uint64(PAIR_FLAGS) << _QFLAG_SHIFT


#: raw pairs per block of :func:`_cell_pairs`: its index arrays (8 bytes a pair) stay
#: under the 32 MB below which freed memory is reused rather than mapped afresh
PAIR_CHUNK = 2_000_000


def _cell_pairs(E: dict, tris: np.ndarray | None = None) -> np.ndarray:
    """Candidate pairs (i < j, sorted) met in the grid's cells (every pair in one cell
    only: that of its overlap's lower corner)."""
    owner, flags, m = E["owner"], E["flags"], E["m"]
    starts, sizes = E["starts"], E["sizes"]
    blo, bhi = E["lo"], E["hi"]                            # per box, per axis
    qbox = E.get("qbox")
    vpack = E.get("vpack") if tris is not None else None
    ev = elo = ehi = None
    if qbox is None or vpack is None:
        # the exact tests on every pair: the entries' own boxes and vertex ids
        elo = [np.take(x, owner) for x in blo]
        ehi = [np.take(x, owner) for x in bhi]
        ev = E.get("ev")
        if tris is not None and ev is None:
            ev = [np.take(np.ascontiguousarray(tris[:, p]), owner) for p in range(3)]
    keys = []
    quantized = qbox is not None and vpack is not None
    for k in unique_sorted(sizes):
        if k < 2:
            continue
        gs = starts[sizes == k]
        a, b = np.triu_indices(int(k), 1)
        step = max(1, PAIR_CHUNK // len(a))
        for s0 in range(0, len(gs), step):
            g = gs[s0:s0 + step]
            if quantized:
                # per cell (a row) its k entries' words, then every pair of them: the flags
                # (this cell holds the overlap's lower corner, the groups ask for the pair)
                # and the quantized boxes, both from the one word a side (gathered from the
                # row, not the whole grid), the entry indices of the survivors only; then the
                # neighbours (packed ids), then the exact overlap on the few left: the pairs
                # of the tests below
                W = qbox[g[:, None] + np.arange(int(k))]
                wi, wj = W[:, a], W[:, b]
                del W
                f = wi | wj
                f &= _QFLAGS
                ok = f == _QFLAGS
                del f
                ok &= _quantized_overlap(wi, wj)
                del wi, wj
                r, c = np.nonzero(ok)
                i = np.take(g, r)
                j = i + np.take(b, c)
                i += np.take(a, c)
                del r, c
                ok = ~_share_vertex(vpack[i], vpack[j])
                i, j = owner[i[ok]], owner[j[ok]]
                for ax in range(3):                        # the exact overlap, on the boxes
                    ok = (blo[ax][i] <= bhi[ax][j]) & (blo[ax][j] <= bhi[ax][i])
                    i, j = i[ok], j[ok]
                keys.append(np.minimum(i, j) * m + np.maximum(i, j))
                continue
            i = (g[:, None] + a[None, :]).ravel()             # entry indices (same cell)
            j = (g[:, None] + b[None, :]).ravel()
            # this cell holds the overlap's lower corner, and the groups ask for the
            # pair (one byte per entry: cheap first)
            ok = (flags[i] | flags[j]) == PAIR_FLAGS
            i, j = i[ok], j[ok]
            # box overlap axis by axis, each test on the survivors only
            for ax in range(3):
                ok = (elo[ax][i] <= ehi[ax][j]) & (elo[ax][j] <= ehi[ax][i])
                i, j = i[ok], j[ok]
            if ev is not None and len(i):
                # neighbours (a shared vertex) are not tested: on the entries' own copy of
                # the vertex ids (same cell: neighbouring memory)
                vi = [x[i] for x in ev]
                ok = np.ones(len(i), bool)
                for q in range(3):
                    vj = ev[q][j]
                    ok &= (vi[0] != vj) & (vi[1] != vj) & (vi[2] != vj)
                i, j = i[ok], j[ok]
            i, j = owner[i], owner[j]
            keys.append(np.minimum(i, j) * m + np.maximum(i, j))
    if not keys:
        return np.zeros((0, 2), np.int64)
    u = unique_sorted(np.concatenate(keys))
    return np.stack([u // m, u % m], 1)


def _segments_hit_triangles(p0, p1, a, b, c, eps=1e-12):
    """Vectorised Möller–Trumbore: does segment p0→p1 cross triangle abc (interior)?"""
    d = p1 - p0
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > eps * np.maximum(scale, 1e-300)
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = p0 - a
    u = np.einsum("ij,ij->i", s, h) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    tol = 1e-9
    return ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (t >= -tol) & (t <= 1 + tol)


def _rows(P: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``P[idx]`` of an (n, 3) array: the same rows by ``np.take`` (3-10x faster than
    the fancy index here)."""
    return np.take(P, np.ascontiguousarray(idx), axis=0)


def _corners(P: np.ndarray, T: np.ndarray, X: np.ndarray) -> list[np.ndarray]:
    """The three corners (each (k, 3)) of the triangles ``X``: ``P[T[X, c]]``."""
    return [_rows(P, np.take(T[:, c], X)) for c in range(3)]


def _pairs_intersect(P: np.ndarray, T: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
    hit = np.zeros(len(ta), bool)
    ca, cb = _corners(P, T, ta), _corners(P, T, tb)
    for (X, Y) in ((ca, cb), (cb, ca)):
        A, B, C = Y
        for i, j in ((0, 1), (1, 2), (2, 0)):
            hit |= _segments_hit_triangles(X[i], X[j], A, B, C)
    return hit


#: a triangle whose three vertices are all farther than this × the pair's longest
#: edge from the other's plane, on one side, cannot meet it: the exact test's
#: tolerances (1e-9 in the segment parameter and the barycentrics) stay 10× inside
PLANE_SEPARATION = 1e-8


def _plane_separated(P: np.ndarray, T: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                     normals: np.ndarray, longest: np.ndarray) -> np.ndarray:
    """Pairs where one triangle lies strictly on one side of the other's plane (no
    intersection possible; the cheap early reject of Möller's test).  ``normals``:
    unit triangle normals (0 for a degenerate triangle, which is then never
    separated here: the exact test decides); ``longest``: each triangle's longest edge."""
    Pt = np.ascontiguousarray(P.T)
    thr = PLANE_SEPARATION * np.maximum(longest[ta], longest[tb])
    out = np.zeros(len(ta), bool)
    for X, Y in ((ta, tb), (tb, ta)):                      # Y's vertices against X's plane
        nx = [np.take(normals[:, ax], X) for ax in range(3)]
        a0 = np.take(Pt, T[X, 0], axis=1)
        h = []
        for k in range(3):
            d = np.take(Pt, T[Y, k], axis=1) - a0
            h.append(nx[0] * d[0] + nx[1] * d[1] + nx[2] * d[2])
        lo = np.minimum(np.minimum(h[0], h[1]), h[2])
        hi = np.maximum(np.maximum(h[0], h[1]), h[2])
        out |= (lo > thr) | (hi < -thr)
    return out


def _plane_data(P: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit normal, longest edge) of every triangle, for :func:`_plane_separated`."""
    p0, p1, p2 = (_rows(P, T[:, k]) for k in range(3))
    longest = np.sqrt(np.max([np.einsum("ij,ij->i", d, d) for d in (p1 - p0, p2 - p1, p0 - p2)], axis=0))
    return corner_normals(p0, p1, p2), longest


def intersecting_pairs(P: np.ndarray, T: np.ndarray, candidates: np.ndarray, chunk: int = 2_000_000) -> np.ndarray:
    """The candidate pairs whose triangles cross: pairs separated by a plane are
    dropped first (on a smooth surface most near pairs are), the rest get the exact
    segment–triangle tests both ways."""
    if len(candidates) == 0:
        return np.zeros((0, 2), np.int64)
    # the plane data of the candidates' triangles only (a query about the changed part of
    # a large surface meets a fraction of it)
    used = np.zeros(len(T), bool)
    used[candidates.ravel()] = True
    if used.sum() * 2 < len(T):
        sub = np.flatnonzero(used)
        n_s, l_s = _plane_data(P, T[sub])
        normals = np.zeros((len(T), 3))
        longest = np.zeros(len(T))
        normals[sub], longest[sub] = n_s, l_s
    else:
        normals, longest = _plane_data(P, T)
    out = []
    for s in range(0, len(candidates), chunk):
        c = candidates[s:s + chunk]
        c = c[~_plane_separated(P, T, c[:, 0], c[:, 1], normals, longest)]
        out.append(c[_pairs_intersect(P, T, c[:, 0], c[:, 1])])
    return np.concatenate(out)


def _boxes(P: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners of the triangles' bounding boxes: by corner minima (a
    ``P[T].min(1)`` reduces over the middle axis, ~7x slower)."""
    a, b, c = (np.take(P, np.ascontiguousarray(T[:, k]), axis=0) for k in range(3))
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)


def _cell_size(P, T) -> float:
    # the mean of one edge per triangle, on an evenly spaced sample of at most ~100k
    # triangles: the grid's cell only sets the cost, never the pairs found
    Ts = T[::max(1, len(T) // 100_000)]
    e = _rows(P, Ts[:, 1]) - _rows(P, Ts[:, 0])
    mean_edge = float(np.sqrt(np.einsum("ij,ij->i", e, e)).mean()) if len(T) else 1.0
    return max(mean_edge * 1.5, 1e-12)


#: triangles from which the self-intersection test is split over the idle cores
#: (forked workers, each taking a range of grid cells: the fork costs ~10 ms)
SI_PARALLEL_MIN = 200_000
#: crossing pairs a forked worker reports; a slab with more is tested again here
SI_SHARE_PAIRS = 100_000


def _crossing_in_cells(P, T, E) -> np.ndarray:
    cand = _cell_pairs(E, T)
    return intersecting_pairs(P, T, cand) if len(cand) else cand


def pair_keys(pairs: np.ndarray, n_tris: int) -> np.ndarray:
    """One int64 key per pair of triangle ids (either order), ``min * n_tris + max``: to tell
    which crossing pairs of a moved surface its input already had (``np.isin`` of the keys)."""
    p = np.sort(np.asarray(pairs, np.int64).reshape(-1, 2), axis=1)
    return p[:, 0] * np.int64(n_tris) + p[:, 1]


def self_intersecting_pairs(points: np.ndarray, tris: np.ndarray, max_pairs: int | None = None,
                            groups: np.ndarray | None = None) -> np.ndarray:
    """(k, 2) pairs of triangle ids that cross each other (not merely touching
    neighbours), sorted.  From ``SI_PARALLEL_MIN`` triangles the grid is split into
    slabs of cells along x over the cores that are idle now
    (``parallel.process_workers``), each built and tested in its own worker: each
    pair is met in one cell only, so the slabs are independent.

    ``groups``: (m,) values 1, 2 or 3 per triangle; only the pairs whose groups OR to
    3 are tested and reported (see :data:`ALL_PAIRS`): exactly the pairs of the
    whole-surface test that have a triangle in group 3 or one in each of groups 1
    and 2, at a cost in proportion to the grid cells where such pairs can be met."""
    P = np.ascontiguousarray(points, np.float64)
    T = np.ascontiguousarray(tris, np.int64)
    if len(T) < 2:
        return np.zeros((0, 2), np.int64)
    if groups is not None:
        groups = np.asarray(groups, np.uint8)
        if len(groups) != len(T):
            raise ValueError(f"groups has {len(groups)} values for {len(T)} triangles")
        if (groups == ALL_PAIRS).all():
            groups = None
        elif not (groups & 2).any() or not (groups & 1).any():
            return np.zeros((0, 2), np.int64)             # no pair ORs to 3
    if groups is not None and np.isfinite(P).all():
        # the kept triangles (groups 1, 2) that can meet an asked partner, from a flag per
        # vertex against the partners' bounding box, before any box (the subset of
        # ``_boxes_asked`` below, without the boxes of the whole surface: at 1M triangles
        # 0.2 s of connect surfaces' output check)
        cell = _cell_size(P, T)
        sub = _near_changed(P, T, groups, cell)
        if sub is not None:
            return _subset_pairs(P, T, sub, None, cell, _grid_origin(P, T), groups)
    lo, hi = _boxes(P, T)
    cell, origin = _cell_size(P, T), _column_min(lo)
    if groups is not None:
        # only the boxes that can meet an asked partner go on
        sub = np.flatnonzero(_boxes_asked(lo, hi, groups, cell))
        if len(sub) < 2 or len(sub) < 0.75 * len(T):
            return _subset_pairs(P, T, sub, (lo, hi), cell, origin, groups)
    return _self_pairs(P, T, lo, hi, cell, origin, groups)


def _subset_pairs(P, T, sub, boxes, cell, origin, groups) -> np.ndarray:
    """The crossing pairs among the triangles ``sub`` (sorted ids), as ids of ``T`` (``sub``
    increases, so the order of the pairs is kept).  ``boxes``: the boxes of all of ``T``
    when known (else those of the subset are computed).  The cell from the subset's own
    triangles when they are larger: a band across a gap is a few long triangles among
    small ones, each entered in thousands of the whole's cells."""
    if len(sub) < 2:
        return np.zeros((0, 2), np.int64)
    Ts = np.take(T, sub, axis=0)                          # (T[sub]: the same rows, faster)
    if boxes is None:
        lo_s, hi_s = _boxes(P, Ts)
    else:
        lo_s, hi_s = np.take(boxes[0], sub, axis=0), np.take(boxes[1], sub, axis=0)
    pairs = _self_pairs(P, Ts, lo_s, hi_s, max(cell, _cell_size(P, Ts)), origin, groups[sub])
    return sub[pairs] if len(pairs) else pairs


def _near_changed(P: np.ndarray, T: np.ndarray, groups: np.ndarray, cell: float) -> np.ndarray | None:
    """The triangles :func:`_boxes_asked` keeps (sorted ids), without the boxes of the
    kept (group 1 and 2) triangles: a box misses its partners' bounding box (the boxes
    with bit 2 for a group-1 triangle, with bit 1 for a group-2 one; one cell of margin)
    on an axis exactly when its three vertices are all below it or all above, one flag
    per vertex, axis side and partner set.  None when the subset would not be used
    (three quarters of the triangles or more)."""
    keep = groups == ALL_PAIRS
    flag = np.zeros(len(P), np.uint16)
    mine_groups = []
    for mine, bit, shift in ((1, 2, 0), (2, 1, 6)):
        if not (groups == mine).any():
            continue
        partners = (groups & bit) > 0
        # the partners' bounding box: of the points they use (the min and max of their
        # boxes' corners, the same values)
        if partners.all():
            pts = P
        else:
            used = np.zeros(len(P), bool)
            used[np.compress(partners, T, axis=0).reshape(-1)] = True
            pts = np.compress(used, P, axis=0)      # (P[used]: the same rows, faster)
        blo = _column_min(pts) - cell
        bhi = _column_max(pts) + cell
        for ax in range(3):
            x = P[:, ax]
            flag |= (x < blo[ax]).astype(np.uint16) << np.uint16(shift + 2 * ax)
            flag |= (x > bhi[ax]).astype(np.uint16) << np.uint16(shift + 2 * ax + 1)
        mine_groups.append((mine, shift))
    out = np.take(flag, T[:, 0])
    out &= np.take(flag, T[:, 1])
    out &= np.take(flag, T[:, 2])
    for mine, shift in mine_groups:
        keep |= (groups == mine) & (((out >> np.uint16(shift)) & np.uint16(0x3F)) == 0)
    sub = np.flatnonzero(keep)
    return sub if len(sub) < 0.75 * len(T) else None


def _grid_origin(P: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``_column_min`` of all the triangles' lower corners: of the points they use."""
    seen = np.zeros(len(P), bool)
    seen[T.reshape(-1)] = True
    return _column_min(P if seen.all() else np.compress(seen, P, axis=0))


def _self_pairs(P, T, lo, hi, cell, origin, groups) -> np.ndarray:
    """:func:`self_intersecting_pairs` on the boxes ``lo``, ``hi`` of ``T``.

    Split over cores (from ``SI_PARALLEL_MIN`` triangles, :func:`_x_slabs`), each forked
    worker builds the grid of one slab of cells along x (the boxes touching it, entered in
    its cells only) and tests its pairs: every pair is met in the cell of its overlap's
    lower corner, which lies in one slab and holds both boxes, so the slabs' pairs are
    those of the whole grid (a pair with a large triangle, met in several cells, is
    reported once: the repeats are removed here)."""
    workers = 1
    if len(T) >= SI_PARALLEL_MIN:
        from .parallel import process_workers

        workers = process_workers()
    shares = _x_slabs(lo, hi, cell, origin, workers) if workers >= 2 else []
    if len(shares) < 2:
        E = _grid_entries(lo, hi, cell, origin, groups, T, P)
        del lo, hi
        return _crossing_in_cells(P, T, E)
    from .parallel import forked_fill

    ilo_x = np.floor((lo[:, 0] - origin[0]) / cell)   # the grid's own cells (its arithmetic)
    ihi_x = np.floor((hi[:, 0] - origin[0]) / cell)
    K = SI_SHARE_PAIRS

    def slab(share) -> np.ndarray:
        _, x0, x1 = share
        sel = np.flatnonzero((ihi_x >= x0) & (ilo_x < x1))
        if len(sel) < 2:
            return np.zeros((0, 2), np.int64)
        Ts = np.take(T, sel, axis=0)
        E = _grid_entries(np.take(lo, sel, axis=0), np.take(hi, sel, axis=0), cell, origin, None if groups is None else groups[sel], Ts, P,
                          xcells=(x0, x1))
        hits = _crossing_in_cells(P, Ts, E)
        return sel[hits] if len(hits) else hits             # (sel increases: i < j kept)

    def run(share, out):
        hits = slab(share)
        block = out[share[0] * (K + 1):(share[0] + 1) * (K + 1)]
        block[0, 0] = len(hits) if len(hits) <= K else -1
        if len(hits) <= K:
            block[1:1 + len(hits)] = hits

    out = forked_fill(len(shares) * (K + 1), 2, shares, run)
    parts = []
    for share in shares:
        block = out[share[0] * (K + 1):(share[0] + 1) * (K + 1)]
        cnt = int(block[0, 0])
        parts.append(slab(share) if cnt < 0 else block[1:1 + cnt].astype(np.int64))
    hits = np.concatenate(parts)
    # sorted, and each pair once (a pair with a large triangle can be met in cells of
    # two slabs)
    m = np.int64(len(T))
    u = unique_sorted(hits[:, 0] * m + hits[:, 1])
    return np.stack([u // m, u % m], 1)


def _x_slabs(lo: np.ndarray, hi: np.ndarray, cell: float, origin: np.ndarray,
             workers: int) -> list[tuple[int, int, int]]:
    """(share, first x cell, end x cell): slabs of grid cells along x, each holding about as
    many entries (the work of a slab is about its entries: a box is counted, with the
    cells it touches, in the slab of its lower cell)."""
    ix = np.floor((lo[:, 0] - origin[0]) / cell)
    if not len(ix) or not np.isfinite(ix).all() or not np.isfinite(hi).all():
        return []
    cells = np.ones(len(ix))
    for ax in range(3):
        cells *= np.floor((hi[:, ax] - origin[ax]) / cell) - np.floor((lo[:, ax] - origin[ax]) / cell) + 1
    ix = ix.astype(np.int64)
    first, end = int(ix.min()), int(ix.max()) + 1
    work = np.cumsum(np.bincount(ix - first, weights=cells))
    cuts = first + np.searchsorted(work, work[-1] * np.arange(1, workers) / workers)
    b = unique_sorted(np.r_[first, cuts, end]).astype(np.int64)
    # the last slab also takes every cell beyond the boxes' lower cells (their upper ends)
    b[-1] = np.iinfo(np.int64).max // 4
    b[0] = np.iinfo(np.int64).min // 4
    return [(s, int(b[s]), int(b[s + 1])) for s in range(len(b) - 1)]


def surfaces_intersect(p1, t1, p2, t2) -> np.ndarray:
    """Pairs (i in surface 1, j in surface 2) of crossing triangles: the grid holds only
    the cells both surfaces' triangles touch (groups 1 and 2)."""
    P = np.vstack([p1, p2])
    T = np.vstack([t1, np.asarray(t2) + len(p1)])
    n1 = len(t1)
    if n1 == 0 or len(T) == n1:
        return np.zeros((0, 2), np.int64)
    groups = np.r_[np.ones(n1, np.uint8), np.full(len(T) - n1, 2, np.uint8)]
    lo, hi = _boxes(P, T)
    cand = _grid_candidates(lo, hi, _cell_size(P, T), _column_min(lo), T, groups, P)
    hits = intersecting_pairs(P, T, cand)
    hits[:, 1] -= n1
    return hits
