"""Element quality measures in [0, 1] (1 = equilateral / regular)."""

from __future__ import annotations

import numpy as np


def triangle_quality(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """4·√3·area / Σ edge²: 1 for an equilateral triangle, 0 for a collapsed one."""
    p = points[tris]
    e0, e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(e0, -e2), axis=1)
    s = (e0 ** 2).sum(1) + (e1 ** 2).sum(1) + (e2 ** 2).sum(1)
    return np.divide(4.0 * np.sqrt(3.0) * area, s, out=np.zeros_like(s), where=s > 0)


def tet_quality(points: np.ndarray, tets: np.ndarray, volumes: np.ndarray | None = None) -> np.ndarray:
    """Mean-ratio quality 12·(3|V|)^(2/3) / Σ edge² (1 for a regular tetrahedron), signed by V.
    ``volumes``: the signed volumes (``topology.tet_volumes``) when the caller has them."""
    if volumes is None:
        p = points[tets]
        a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
        vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    else:
        vol = volumes
    # squared edge lengths from coordinate columns (no (T, 4, 3) gather): x² + y² + z²
    # in the order (e ** 2).sum(1) adds them, so the same bits
    P = np.ascontiguousarray(np.asarray(points, np.float64).T)
    T = np.asarray(tets)
    cols = [[P[ax][T[:, k]] for k in range(4)] for ax in range(3)]
    s = None
    for i, j in ((1, 0), (2, 0), (3, 0), (2, 1), (3, 1), (3, 2)):
        e2 = None
        for ax in range(3):
            d = cols[ax][i] - cols[ax][j]
            d *= d
            e2 = d if e2 is None else e2 + d
        s = e2 if s is None else s + e2
    q = np.divide(12.0 * (3.0 * np.abs(vol)) ** (2.0 / 3.0), s, out=np.zeros_like(s), where=s > 0)
    return np.sign(vol) * q


def edge_lengths(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Unique edge lengths of triangles or tetrahedra."""
    cells = np.asarray(cells, np.int64)
    k = cells.shape[1]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)] if k <= 4 else \
        [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    if len(cells) and int(cells.min()) >= 0 and int(cells.max()) < 2 ** 31:
        # each edge packed (low id << 32 | high id) into one int64: a 1-D unique in the
        # same (lexicographic) order as np.unique(axis=0), ~5x faster
        key = np.concatenate([(np.minimum(cells[:, i], cells[:, j]) << 32) | np.maximum(cells[:, i], cells[:, j])
                              for i, j in pairs])
        key.sort()  # (np.unique hashes first: 3x slower here)
        key = key[np.r_[True, key[1:] != key[:-1]]]
        e0, e1 = key >> 32, key & 0xFFFFFFFF
        return np.linalg.norm(points[e0] - points[e1], axis=1)
    e = np.concatenate([cells[:, [i, j]] for i, j in pairs])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)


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

