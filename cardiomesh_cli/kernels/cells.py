"""Cell kernels shared by the volume algorithms and checks: unique rows, packed
int64 face keys, the vertex tables of tetrahedra and hexahedra, hex faces and volumes."""

from __future__ import annotations

import numpy as np
from ..mesh import VolumeMesh


# ----------------------------------------------------------------- unique keys


def unique_rows(rows: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Group equal rows of a small-width integer array (sort each row first when
    the order within a row does not matter).  Returns (count, inverse, index of
    one row of each group).  Deterministic: the same rows give the same result."""
    rows = np.asarray(rows, np.int64)
    m, k = rows.shape
    if m == 0:
        return 0, np.zeros(0, np.int64), np.zeros(0, np.int64)
    hi = int(rows.max()) + 1
    if hi ** k < 2 ** 62:  # pack into one int64 key (exact)
        key = rows[:, 0].copy()
        for j in range(1, k):
            key *= hi
            key += rows[:, j]
        exact = True
    else:  # a 64-bit mixing hash of the row, verified after sorting
        with np.errstate(over="ignore"):
            key = (rows[:, 0] * hi + rows[:, 1]).astype(np.uint64)
            for j in range(2, k, 2):
                part = rows[:, j] * hi + (rows[:, j + 1] if j + 1 < k else 0)
                key = (key ^ (key >> np.uint64(31))) * np.uint64(0xBF58476D1CE4E5B9) + part.astype(np.uint64)
            key = (key ^ (key >> np.uint64(29))) * np.uint64(0x94D049BB133111EB)
        exact = False
    order = np.argsort(key)
    sk = key[order]
    new = np.empty(m, bool)
    new[0] = True
    np.not_equal(sk[1:], sk[:-1], out=new[1:])
    if not exact:
        same = np.flatnonzero(~new[1:])  # adjacent equal hashes must be equal rows
        if len(same) and np.any(rows[order[same]] != rows[order[same + 1]]):
            order = np.lexsort(rows.T[::-1])  # a hash collision: exact lexsort instead
            sr = rows[order]
            new[1:] = np.any(sr[1:] != sr[:-1], axis=1)
    gid = np.cumsum(new) - 1
    inv = np.empty(m, np.int64)
    inv[order] = gid
    return int(gid[-1]) + 1, inv, order[new]


def sorted_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=-1)


KEY_BITS = 21  # three vertex ids of < 2**21 each pack into one int64


def tri_keys(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """One int64 key per triangle (a[i], b[i], c[i]), independent of the vertex order:
    the ids sorted by a 3-comparator network and packed 21 bits each."""
    a, b = np.minimum(a, b), np.maximum(a, b)
    b, c = np.minimum(b, c), np.maximum(b, c)
    a, b = np.minimum(a, b), np.maximum(a, b)
    key = a.astype(np.int64) << (2 * KEY_BITS)
    key |= b.astype(np.int64) << KEY_BITS
    key |= c
    return key


def keys_fit(n_points: int) -> bool:
    return n_points < 2 ** KEY_BITS


#: cells per block of the chunked key builders (their temporaries stay in cache)
KEY_CHUNK = 1 << 16


def _tet_face_groups(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted distinct face keys, how many tetrahedra use each) by one sort of the
    4T face keys (needs vertex ids < 2**21).  The keys are those of ``tri_keys``:
    each tet's ids sorted once (a < b < c < d), its faces are abc, abd, acd, bcd
    already in order, packed by blocks into one array (3x faster than four
    ``tri_keys`` passes over the whole mesh)."""
    t = np.asarray(tets)
    m = len(t)
    key = np.empty(4 * m, np.int64)
    for lo in range(0, m, KEY_CHUNK):
        hi = min(lo + KEY_CHUNK, m)
        a, b, c, d = sort4(*np.ascontiguousarray(t[lo:hi].T).astype(np.int64))
        a <<= 2 * KEY_BITS
        c21 = c << KEY_BITS
        ab = b << KEY_BITS
        ab |= a
        np.bitwise_or(ab, c, out=key[lo:hi])
        np.bitwise_or(ab, d, out=key[m + lo:m + hi])
        a |= c21
        np.bitwise_or(a, d, out=key[2 * m + lo:2 * m + hi])
        b <<= 2 * KEY_BITS
        b |= c21
        np.bitwise_or(b, d, out=key[3 * m + lo:3 * m + hi])
    key.sort()
    first = np.empty(len(key), bool)
    if len(key):
        first[0] = True
        np.not_equal(key[1:], key[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    return key[starts], np.diff(np.append(starts, len(key)))


def tet_face_groups(mesh: VolumeMesh) -> tuple[np.ndarray, np.ndarray]:
    """``_tet_face_groups(mesh.cells)`` computed once per mesh: the conformity checks of
    one result (surface kept, no hanging nodes, output requirements) share one sort of
    the 4T face keys.  Cached on the mesh with a CRC of the cells, so a mesh whose
    cells change gets new groups."""
    import zlib

    cells = np.ascontiguousarray(mesh.cells)
    stamp = (cells.shape, zlib.crc32(cells.view(np.uint8)))
    hit = getattr(mesh, "_face_groups", None)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    groups = _tet_face_groups(cells)
    object.__setattr__(mesh, "_face_groups", (stamp, groups))
    return groups


def in_sorted(keys: np.ndarray, sorted_keys: np.ndarray) -> np.ndarray:
    """Membership of each key in a sorted array of keys."""
    if len(sorted_keys) == 0:
        return np.zeros(len(keys), bool)
    i = np.searchsorted(sorted_keys, keys)
    i[i == len(sorted_keys)] = 0
    return sorted_keys[i] == keys


def decode_keys(keys: np.ndarray) -> np.ndarray:
    m = (1 << KEY_BITS) - 1
    return np.stack([keys >> (2 * KEY_BITS), (keys >> KEY_BITS) & m, keys & m], axis=1)




#: for a positively oriented tet (0,1,2,3): each corner followed by the other
#: three in right-handed order (even permutations of 0123)
TET_CORNERS = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
TET_FACES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


# VTK hexahedron: corner -> parametric (u, v, w) in {0, 1}^3
HEX_PARAM = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
HEX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                       [0, 4], [1, 5], [2, 6], [3, 7]])
#: faces outward for a positive hex (VTK order)
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
QUAD_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])


def sort4(a, b, c, d):
    """Column-wise sort of four equal-length arrays (a 5-comparator network)."""
    a, b = np.minimum(a, b), np.maximum(a, b)
    c, d = np.minimum(c, d), np.maximum(c, d)
    a, c = np.minimum(a, c), np.maximum(a, c)
    b, d = np.minimum(b, d), np.maximum(b, d)
    b, c = np.minimum(b, c), np.maximum(b, c)
    return a, b, c, d



# ----------------------------------------------------------------- hex checks

_GAUSS = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def hex_volumes(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Exact volume of trilinear hexahedra (2×2×2 Gauss quadrature of det J)."""
    p = points[np.asarray(hexes, np.int64)]  # (H, 8, 3)
    s = 2.0 * HEX_PARAM - 1.0  # corner signs in [-1, 1]^3
    vol = np.zeros(len(p))
    for xi in _GAUSS:
        for eta in _GAUSS:
            for zeta in _GAUSS:
                x = np.array([xi, eta, zeta])
                # dN/dx_a for trilinear shape functions N_c = prod (1 + s_c x)/8
                grads = np.empty((8, 3))
                for a in range(3):
                    others = [b for b in range(3) if b != a]
                    grads[:, a] = s[:, a] * (1 + s[:, others[0]] * x[others[0]]) * (1 + s[:, others[1]] * x[others[1]]) / 8.0
                J = np.einsum("hci,ca->hia", p, grads)  # (H, 3, 3)
                vol += np.linalg.det(J)
    return vol


def hex_faces(hexes: np.ndarray) -> np.ndarray:
    """(6H, 4) faces of each hexahedron, outward for a positive hex."""
    return np.asarray(hexes, np.int64)[:, HEX_FACES].reshape(-1, 4)


def quad_keys(a, b, c, d):
    """(int64 key of the three smallest ids, the largest id) of each quad (a, b, c, d)."""
    a, b, c, d = sort4(a, b, c, d)
    key = a.astype(np.int64) << (2 * KEY_BITS)
    key |= b.astype(np.int64) << KEY_BITS
    key |= c
    return key, d


def signed6(points, tets):
    """6 × signed volume of each tetrahedron (component arithmetic: no big temporaries)."""
    p0 = points[tets[:, 0]]
    a = points[tets[:, 1]] - p0
    b = points[tets[:, 2]] - p0
    c = points[tets[:, 3]] - p0
    return (a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1]) + a[:, 1] * (b[:, 2] * c[:, 0] - b[:, 0] * c[:, 2])
            + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0]))
