"""Element quality measures in [0, 1] (1 = equilateral / regular)."""

from __future__ import annotations

import numpy as np


def triangle_quality(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """4·√3·area / Σ edge²: 1 for an equilateral triangle, 0 for a collapsed one.

    By blocks of coordinate columns (no (m, 3, 3) gather): the operations of
    ``e0, e1, e2 = p1 - p0, p2 - p1, p0 - p2; area = |e0 × -e2| / 2`` in the same
    order, so the same bits, 3x faster on a million triangles."""
    from .topology import _cross, _triangle_blocks

    def block(c):
        e0 = [c[ax][1] - c[ax][0] for ax in range(3)]
        e1 = [c[ax][2] - c[ax][1] for ax in range(3)]
        e2 = [c[ax][0] - c[ax][2] for ax in range(3)]
        x0, x1, x2 = _cross(e0, [-x for x in e2])
        area = 0.5 * np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        s = None
        for e in (e0, e1, e2):
            se = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
            s = se if s is None else s + se
        return np.divide(4.0 * np.sqrt(3.0) * area, s, out=np.zeros_like(s), where=s > 0)

    return _triangle_blocks(points, tris, block)


def tet_quality(points: np.ndarray, tets: np.ndarray, volumes: np.ndarray | None = None) -> np.ndarray:
    """Mean-ratio quality 12·(3|V|)^(2/3) / Σ edge² (1 for a regular tetrahedron), signed by V.
    ``volumes``: the signed volumes (``topology.tet_volumes``) when the caller has them."""
    return tet_volumes_quality(points, tets, volumes)[1]


def tet_volumes_quality(points: np.ndarray, tets: np.ndarray,
                        volumes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(signed volumes, ``tet_quality``) of each tetrahedron from one gather of the
    corner coordinates, by blocks that stay in cache (bounded memory at any size).
    The volumes have the bits of ``topology.tet_volumes``."""
    from .topology import TET_CHUNK, _tet_volumes_block

    P = np.ascontiguousarray(np.asarray(points, np.float64).T)
    T = np.asarray(tets)
    if T.dtype.kind not in "iu":
        T = T.astype(np.int64)
    vol = np.empty(len(T)) if volumes is None else np.asarray(volumes, np.float64)
    q = np.empty(len(T))
    for lo in range(0, len(T), TET_CHUNK):
        t = np.ascontiguousarray(T[lo:lo + TET_CHUNK].T)
        v, cols, (a, b, c) = _tet_volumes_block(P, t)
        if volumes is None:
            vol[lo:lo + TET_CHUNK] = v
        else:
            v = vol[lo:lo + TET_CHUNK]
        # Σ of the six squared edge lengths, x² + y² + z² per edge in the order
        # (e ** 2).sum(1) adds them, edges (1,0) (2,0) (3,0) (2,1) (3,1) (3,2): the same bits
        s = None
        for i, j, first in ((1, 0, a), (2, 0, b), (3, 0, c), (2, 1, None), (3, 1, None), (3, 2, None)):
            e2 = None
            for ax in range(3):
                d = first[ax] * first[ax] if first is not None else cols[ax][i] - cols[ax][j]
                if first is None:
                    d *= d
                e2 = d if e2 is None else e2 + d
            s = e2 if s is None else s + e2
        qb = np.divide(12.0 * (3.0 * np.abs(v)) ** (2.0 / 3.0), s, out=np.zeros_like(s), where=s > 0)
        q[lo:lo + TET_CHUNK] = np.sign(v) * qb
    return vol, q


def unique_edge_keys(cells: np.ndarray) -> np.ndarray:
    """Sorted distinct edges of triangles or tetrahedra (vertex ids < 2**31), each
    packed ``low id << 32 | high id`` into one int64: each cell's ids sorted once by
    a comparator network, its edges are then pairs of sorted ids (no min/max per
    edge), packed by blocks into one array; one in-place sort, then the distinct
    keys.  The lexicographic order of ``np.unique(edges, axis=0)``."""
    from .cells import KEY_CHUNK, sort4

    cells = np.asarray(cells)
    m, k = cells.shape
    pairs = [(0, 1), (0, 2), (1, 2)] if k == 3 else [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    key = np.empty(len(pairs) * m, np.int64)
    for lo in range(0, m, KEY_CHUNK):
        hi = min(lo + KEY_CHUNK, m)
        c = np.ascontiguousarray(cells[lo:hi].T).astype(np.int64)
        if k == 3:
            a, b = np.minimum(c[0], c[1]), np.maximum(c[0], c[1])
            b, cc = np.minimum(b, c[2]), np.maximum(b, c[2])
            srt = [np.minimum(a, b), np.maximum(a, b), cc]
        else:
            srt = list(sort4(*c))
        shifted = [x << 32 for x in srt[:-1]]
        for n, (i, j) in enumerate(pairs):
            np.bitwise_or(shifted[i], srt[j], out=key[n * m + lo:n * m + hi])
    key.sort()  # (np.unique hashes first: 3x slower here)
    return key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key


def edge_lengths(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Unique edge lengths of triangles, tetrahedra or hexahedra (in the lexicographic
    order of the edges' sorted vertex pairs)."""
    cells = np.asarray(cells)
    if cells.dtype.kind not in "iu":
        cells = cells.astype(np.int64)
    k = cells.shape[1]
    if k in (3, 4) and len(cells) and int(cells.min()) >= 0 and int(cells.max()) < 2 ** 31:
        key = unique_edge_keys(cells)
        e0, e1 = key >> 32, key & 0xFFFFFFFF
        # by coordinate columns (no (E, 3) gathers): dx² + dy² + dz² in the order
        # np.linalg.norm(axis=1) adds them, so the same bits, 3x faster
        X = np.ascontiguousarray(np.asarray(points, np.float64).T)
        s = None
        for ax in range(3):
            d = X[ax][e0] - X[ax][e1]
            d *= d
            s = d if s is None else s + d
        return np.sqrt(s)
    cells = cells.astype(np.int64)
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)] if k <= 4 else \
        [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    e = np.concatenate([cells[:, [i, j]] for i, j in pairs])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)


def median_edge_length(points: np.ndarray, tris: np.ndarray, sample: int = 65536) -> float:
    """The median edge length of a triangle surface, from its edges of about ``sample``
    triangles evenly spread (a typical length, not a statistic: 1M triangles cost what 65k
    do); 0 without triangles."""
    tris = np.asarray(tris)
    if not len(tris):
        return 0.0
    return float(np.median(edge_lengths(points, tris[:: max(1, len(tris) // sample)])))


def hex_scaled_jacobian(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Minimum scaled Jacobian over the 8 corners of each hexahedron (VTK ordering).

    At each corner the three edge vectors to its neighbours (in right-handed order)
    are normalised and their triple product taken: 1 for a cube corner, ≤ 0 for an
    inverted or degenerate corner.
    """
    hexes = np.asarray(hexes)
    if hexes.dtype.kind not in "iu":
        hexes = hexes.astype(np.int64)
    # corner -> its three neighbours in right-handed order for VTK hex numbering
    nb = np.array([[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7],
                   [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]])
    # the 12 edges, each normalised once; a corner's vector to a neighbour is ± an edge
    edges = np.array([(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
                      (0, 4), (1, 5), (2, 6), (3, 7)])
    eid = {}
    for k, (i, j) in enumerate(edges):
        eid[i, j], eid[j, i] = (k, 1.0), (k, -1.0)
    col = np.array([[eid[c, n][0] for n in nb[c]] for c in range(8)])  # (8, 3) edge ids
    sign = np.prod([[eid[c, n][1] for n in nb[c]] for c in range(8)], axis=1)  # (8,)
    points = np.asarray(points, np.float64)
    xyz = [np.ascontiguousarray(points[:, k]) for k in range(3)]
    out = np.empty(len(hexes))
    chunk = 1 << 16  # rows of 64k values stay in cache; bounded memory on any size
    for lo in range(0, len(hexes), chunk):
        ht = np.ascontiguousarray(hexes[lo:lo + chunk].T)  # (8, m)
        c = [x[ht] for x in xyz]  # per coordinate: (8, m)
        e = np.empty((3, 12, ht.shape[1]))
        for k in range(3):
            np.subtract(c[k][edges[:, 1]], c[k][edges[:, 0]], out=e[k])
        n = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        np.maximum(n, 1e-300, out=n)
        e /= n
        best = None
        for corner in range(8):
            (ax, ay, az), (bx, by, bz), (dx, dy, dz) = (e[:, col[corner, m]] for m in range(3))
            j = ax * (by * dz - bz * dy) + ay * (bz * dx - bx * dz) + az * (bx * dy - by * dx)
            if sign[corner] < 0:
                np.negative(j, out=j)
            best = j if best is None else np.minimum(best, j, out=best)
        out[lo:lo + chunk] = best
    return out


def summary(values: np.ndarray) -> dict:
    if values.size == 0:
        return {}
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {}
    pct = np.percentile(v, [1, 5, 50])
    return {"min": float(v.min()), "p1": float(pct[0]), "p5": float(pct[1]),
            "median": float(pct[2]), "mean": float(v.mean()), "max": float(v.max())}

