"""Volume-mesh kernels: tet→hex with refine-by-splitting, hexahedral checks,
tetrahedral meshing engines (gmsh conforming, fTetWild), tag transfer and
volume-mesh checks.  Shared by ``tethex``, ``tetmesh``, ``refine`` and
``connect meshes`` (and by pipelines, which call them without files).

Heavy libraries (gmsh, pytetwild, igl, mmgpy) are imported inside the functions.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import InputError, MeshError
from .mesh import Surface, VolumeMesh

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


def _sorted_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=-1)


_KEY_BITS = 21  # three vertex ids of < 2**21 each pack into one int64


def _tri_keys(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """One int64 key per triangle (a[i], b[i], c[i]), independent of the vertex order:
    the ids sorted by a 3-comparator network and packed 21 bits each."""
    a, b = np.minimum(a, b), np.maximum(a, b)
    b, c = np.minimum(b, c), np.maximum(b, c)
    a, b = np.minimum(a, b), np.maximum(a, b)
    key = a.astype(np.int64) << (2 * _KEY_BITS)
    key |= b.astype(np.int64) << _KEY_BITS
    key |= c
    return key


def _keys_fit(n_points: int) -> bool:
    return n_points < 2 ** _KEY_BITS


def _tet_face_groups(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted distinct face keys, how many tetrahedra use each) by one sort of the
    4T face keys (needs vertex ids < 2**21)."""
    t = np.ascontiguousarray(np.asarray(tets).T)
    key = np.concatenate([_tri_keys(t[i], t[j], t[k]) for i, j, k in _TET_FACES])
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


def _in_sorted(keys: np.ndarray, sorted_keys: np.ndarray) -> np.ndarray:
    """Membership of each key in a sorted array of keys."""
    if len(sorted_keys) == 0:
        return np.zeros(len(keys), bool)
    i = np.searchsorted(sorted_keys, keys)
    i[i == len(sorted_keys)] = 0
    return sorted_keys[i] == keys


def _decode_keys(keys: np.ndarray) -> np.ndarray:
    m = (1 << _KEY_BITS) - 1
    return np.stack([keys >> (2 * _KEY_BITS), (keys >> _KEY_BITS) & m, keys & m], axis=1)


# ----------------------------------------------------------------- tet -> hex

#: for a positively oriented tet (0,1,2,3): each corner followed by the other
#: three in right-handed order (even permutations of 0123)
_TET_CORNERS = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
_TET_FACES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


def _pair_index(a, b):
    """local tet edge index of (a, b), a != b in 0..3."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    table = {(0, 1): 0, (0, 2): 1, (0, 3): 2, (1, 2): 3, (1, 3): 4, (2, 3): 5}
    return np.vectorize(lambda x, y: table[(int(x), int(y))])(lo, hi)


def _face_index(a, b, c):
    s = np.sort(np.stack([a, b, c]), axis=0)
    table = {(0, 1, 2): 0, (0, 1, 3): 1, (0, 2, 3): 2, (1, 2, 3): 3}
    return np.array([table[tuple(int(v) for v in s[:, i])] for i in range(s.shape[1])])


def _interp_point_data(point_data: dict, sources: list[tuple[np.ndarray, np.ndarray]], n_old: int) -> dict:
    """Extend point arrays to the new points: each block of new points is the mean of
    the given source vertices (edge midpoints, face / cell centres)."""
    out = {}
    for name, arr in point_data.items():
        arr = np.asarray(arr)
        if arr.shape[0] != n_old:
            continue
        parts = [arr]
        for src, _ in sources:
            if arr.dtype.kind == "f":
                parts.append(arr[src].mean(axis=1).astype(arr.dtype))
            else:  # integer labels are not averaged: take the first source
                parts.append(arr[src[:, 0]])
        out[name] = np.concatenate(parts)
    return out


def tet_to_hex(mesh: VolumeMesh) -> VolumeMesh:
    """Each tetrahedron → 4 hexahedra, each boundary triangle → 3 quads (VTK order).

    New points: the midpoint of every edge, the centroid of every face and of
    every tetrahedron, each created once (unique keys over tets and boundary
    triangles together), so the result is conforming and every quad is a face
    of a hexahedron.  Tags and cell arrays are copied to the children.
    """
    if mesh.cell_type != "tetra":
        raise InputError("tet-hex needs a tetrahedral mesh (the input has hexahedra; use --rbs on it instead)")
    pts = mesh.points
    n = len(pts)
    tets = np.array(mesh.cells, np.int64)
    p = pts[tets]
    vol = np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))
    neg = vol < 0
    if neg.any():  # orient positively (swap two vertices): the corner tables assume it
        tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    del p
    faces = np.asarray(mesh.faces, np.int64)
    T, B = len(tets), len(faces)

    # edges: 6 per tet + 3 per boundary triangle
    te = np.sort(tets[:, _TET_EDGES], axis=2).reshape(-1, 2)
    fe = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]], axis=2).reshape(-1, 2)
    n_e, e_inv, e_first = unique_rows(np.concatenate([te, fe]))
    e_nodes = np.concatenate([te, fe])[e_first]
    del te, fe
    tet_e = e_inv[:6 * T].reshape(T, 6) + n
    tri_e = e_inv[6 * T:].reshape(B, 3) + n
    # faces: 4 per tet + 1 per boundary triangle
    tf = np.sort(tets[:, _TET_FACES], axis=2).reshape(-1, 3)
    bf = np.sort(faces, axis=1)
    n_f, f_inv, f_first = unique_rows(np.concatenate([tf, bf]))
    f_nodes = np.concatenate([tf, bf])[f_first]
    del tf, bf
    tet_f = f_inv[:4 * T].reshape(T, 4) + n + n_e
    tri_f = f_inv[4 * T:] + n + n_e
    del e_inv, f_inv
    c0 = n + n_e + n_f
    tet_c = np.arange(T, dtype=np.int64) + c0

    new_pts = np.empty((c0 + T, 3))
    new_pts[:n] = pts
    new_pts[n:n + n_e] = 0.5 * (pts[e_nodes[:, 0]] + pts[e_nodes[:, 1]])
    new_pts[n + n_e:c0] = (pts[f_nodes[:, 0]] + pts[f_nodes[:, 1]] + pts[f_nodes[:, 2]]) / 3.0
    new_pts[c0:] = 0.25 * (pts[tets[:, 0]] + pts[tets[:, 1]] + pts[tets[:, 2]] + pts[tets[:, 3]])

    # hex at corner a with right-handed neighbours b, c, d:
    # [a, m_ab, f_abc, m_ac, m_ad, f_abd, C, f_acd]
    hexes = np.empty((T, 4, 8), np.int64)
    for k, (a, b, c, d) in enumerate(_TET_CORNERS):
        ab, ac, ad = (int(_pair_index(a, x)) for x in (b, c, d))
        fabc, fabd, facd = (int(_face_index(np.array([a]), np.array([y]), np.array([z]))[0])
                            for y, z in ((b, c), (b, d), (c, d)))
        hexes[:, k] = np.stack([tets[:, a], tet_e[:, ab], tet_f[:, fabc], tet_e[:, ac],
                                tet_e[:, ad], tet_f[:, fabd], tet_c, tet_f[:, facd]], axis=1)
    hexes = hexes.reshape(-1, 8)
    # quad at triangle corner a (edges ab, ca): [a, m_ab, f, m_ca], same orientation as the triangle
    quads = np.empty((B, 3, 4), np.int64)
    for k in range(3):
        quads[:, k] = np.stack([faces[:, k], tri_e[:, k], tri_f, tri_e[:, (k + 2) % 3]], axis=1)
    quads = quads.reshape(-1, 4)

    point_data = _interp_point_data(mesh.point_data, [(e_nodes, None), (f_nodes, None), (tets, None)], n)
    vt = None if mesh.volume_tags is None else np.repeat(mesh.volume_tags, 4)
    ft = None if mesh.face_tags is None else np.repeat(mesh.face_tags, 3)
    cell_data = {k: np.repeat(v, 4, axis=0) for k, v in mesh.cell_data.items() if len(v) == T}
    face_data = {k: np.repeat(v, 3, axis=0) for k, v in mesh.face_data.items() if len(v) == B}
    return VolumeMesh(new_pts, hexes, "hexahedron", vt, quads, ft, point_data, cell_data, face_data,
                      dict(mesh.field_data), mesh.tags_source)


# VTK hexahedron: corner -> parametric (u, v, w) in {0, 1}^3
_HEX_PARAM = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
_HEX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                       [0, 4], [1, 5], [2, 6], [3, 7]])
#: faces outward for a positive hex (VTK order)
_HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
_QUAD_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])


def _corner_of(param: np.ndarray, table: np.ndarray) -> int:
    return int(np.flatnonzero((table == param).all(1))[0])


def refine_by_splitting(mesh: VolumeMesh) -> VolumeMesh:
    """One RBS pass: each hexahedron → 8, each quad → 4.

    New points are the edge midpoints, face centres and hexahedron centres, each
    created once (ids from the mesh's unique edges and faces, :func:`hex_topology`),
    so conformity and the quad/hex-face match are kept.  The children are the
    images of the 8 sub-cubes under the trilinear map of the parent, so volume
    (trilinear) is conserved exactly.
    """
    if mesh.cell_type != "hexahedron":
        raise InputError("refine-by-splitting needs a hexahedral mesh")
    out, _ = refine_by_splitting_topo(mesh, hex_topology(mesh.cells, mesh.faces), last=True)
    return out


def tethex(mesh: VolumeMesh, rbs: int = 0, return_topology: bool = False):
    """Tet-hex (paper §2.4.3): tet → 4 hexes, triangle → 3 quads, then ``rbs``
    refine-by-splitting passes (hex → 8, quad → 4).  A tetrahedral input goes
    through :func:`cardiomesh_cli.hexsplit.split` (all passes at once, checked
    against its template); a hexahedral input skips the first step and is split
    pass by pass.  With ``return_topology`` the passes are made one by one and the
    unique edges and faces of the result are returned too (for the exact O(n)
    conformity check) — computed by sorting once, then carried through the passes."""
    if rbs < 0:
        raise InputError("--rbs must be 0 or more")
    if mesh.cell_type == "tetra" and not return_topology:
        from .hexsplit import split

        return split(mesh, rbs)  # all passes at once from the template (checked)
    out = tet_to_hex(mesh) if mesh.cell_type == "tetra" else mesh
    topo = None
    if rbs > 0 or return_topology:
        topo = hex_topology(out.cells, out.faces)
    for k in range(rbs):
        out, topo = refine_by_splitting_topo(out, topo, last=(k == rbs - 1))
    return (out, topo) if return_topology else out


# ----------------------------------------------------------------- RBS with carried topology
#
# After one sorted pass (unique edges and faces of the hex mesh), every further pass
# numbers the new edges and faces from the parent's: a parent edge e gives halves
# 2e, 2e+1; a parent face f gives spokes 2E + 4f + k and quarters 4f + p; a parent hex h
# gives 6 inner edges and 12 inner faces.  No sorting, so a pass costs a few gathers.


class HexTopology:
    """Unique edges and faces of a hexahedral mesh with its boundary quads.

    hex_e (H,12), hex_f (H,6), quad_e (Q,4), quad_f (Q,): ids; edge_nodes (E,2) sorted;
    face_nodes (F,4) in cyclic order; face_edges (F,4): edge k joins face_nodes k, k+1."""

    def __init__(self, hex_e, hex_f, quad_e, quad_f, edge_nodes, face_nodes, face_edges):
        self.hex_e, self.hex_f, self.quad_e, self.quad_f = hex_e, hex_f, quad_e, quad_f
        self.edge_nodes, self.face_nodes, self.face_edges = edge_nodes, face_nodes, face_edges

    @property
    def n_edges(self) -> int:
        return len(self.edge_nodes)

    @property
    def n_faces(self) -> int:
        return len(self.face_nodes)


def _local_edge(a: int, b: int) -> int:
    return next(e for e in range(12) if set(_HEX_EDGES[e]) == {a, b})


#: local edge index of edge k (face vertex k -> k+1) of each local hex face
_HEX_FACE_EDGES = np.array([[_local_edge(f[k], f[(k + 1) % 4]) for k in range(4)] for f in _HEX_FACES])
#: the two local faces that contain each local edge
_EDGE_FACES = np.array([[f for f in range(6) if set(_HEX_EDGES[e]) <= set(_HEX_FACES[f])] for e in range(12)])


def hex_topology(hexes: np.ndarray, quads: np.ndarray) -> HexTopology:
    """The unique edges and faces by sorting (once, on the coarsest hex mesh)."""
    hexes = np.asarray(hexes, np.int64)
    quads = np.asarray(quads, np.int64)
    H, Q = len(hexes), len(quads)
    alle = np.concatenate([_sorted_pairs(hexes[:, _HEX_EDGES[:, 0]], hexes[:, _HEX_EDGES[:, 1]]).reshape(-1, 2),
                           _sorted_pairs(quads[:, _QUAD_EDGES[:, 0]], quads[:, _QUAD_EDGES[:, 1]]).reshape(-1, 2)])
    _, e_inv, e_first = unique_rows(alle)
    edge_nodes = alle[e_first]
    del alle
    hex_e = e_inv[:12 * H].reshape(H, 12)
    quad_e = e_inv[12 * H:].reshape(Q, 4)
    allf = np.concatenate([hexes[:, _HEX_FACES].reshape(-1, 4), quads])
    _, f_inv, f_first = unique_rows(np.sort(allf, axis=1))
    face_nodes = allf[f_first]
    del allf
    hex_f = f_inv[:6 * H].reshape(H, 6)
    quad_f = f_inv[6 * H:]
    alle_f = np.concatenate([hex_e[:, _HEX_FACE_EDGES].reshape(-1, 4), quad_e])
    face_edges = alle_f[f_first]
    return HexTopology(hex_e, hex_f, quad_e, quad_f, edge_nodes, face_nodes, face_edges)


def _position_cols(cols: list, ids: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of ``values[i]`` in row ``ids[i]`` of the table given by its columns
    (present exactly once): ``_position(table[ids], values)`` without the row gather."""
    pos = (cols[1][ids] == values).astype(ids.dtype if ids.dtype.kind == "i" else np.int64)
    for k in range(2, len(cols)):
        pos += k * (cols[k][ids] == values)
    return pos


def _position(rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index of ``values[i]`` in ``rows[i]`` (present exactly once)."""
    return np.argmax(rows == values[:, None], axis=1)


@lru_cache(maxsize=1)
def _rbs_tables():
    """For each child (8) and its local edges (12) / faces (6): the class and the
    parent-local edge, face and corner that define its id."""
    def kind(p):
        return sum(1 for x in p if x == 1)

    def corner(p):
        return _corner_of(np.array(p) // 2, _HEX_PARAM)

    def edge_of(p):  # the parent edge whose midpoint is lattice point p
        ax = [i for i in range(3) if p[i] == 1][0]
        a = list(p); a[ax] = 0
        b = list(p); b[ax] = 2
        return _local_edge(corner(a), corner(b))

    def face_of(p):  # the parent face whose centre is lattice point p
        ax = [i for i in range(3) if p[i] != 1][0]
        corners = set(np.flatnonzero(_HEX_PARAM[:, ax] == p[ax] // 2).tolist())
        return next(f for f in range(6) if set(_HEX_FACES[f]) == corners)

    edges, faces = [], []
    for ci, cj, ck in _HEX_PARAM:
        pts = [(ci + di, cj + dj, ck + dk) for di, dj, dk in _HEX_PARAM]
        row = []
        for a, b in _HEX_EDGES:
            p, q = sorted((pts[a], pts[b]), key=kind)
            kp, kq = kind(p), kind(q)
            if (kp, kq) == (0, 1):
                row.append(("a", edge_of(q), corner(p)))
            elif (kp, kq) == (1, 2):
                row.append(("b", edge_of(p), face_of(q)))
            else:
                assert (kp, kq) == (2, 3)
                row.append(("c", face_of(p), 0))
        edges.append(row)
        row = []
        for fv in _HEX_FACES:
            q = [pts[v] for v in fv]
            ax = next(i for i in range(3) if len({x[i] for x in q}) == 1)
            if q[0][ax] in (0, 2):
                c = next(x for x in q if kind(x) == 0)
                row.append(("a", face_of(tuple(1 if i != ax else q[0][ax] for i in range(3))), corner(c)))
            else:
                m = next(x for x in q if kind(x) == 1)
                row.append(("b", edge_of(m), 0))
        faces.append(row)
    return edges, faces




def refine_by_splitting_topo(mesh: VolumeMesh, topo: HexTopology, last: bool = False) -> tuple[VolumeMesh, HexTopology]:
    """One RBS pass using (and returning) the carried topology: no sorting.  Ids are
    int32 while they fit; ``last`` skips what only a further pass needs."""
    pts = mesh.points
    n = len(pts)
    hexes = np.asarray(mesh.cells, np.int64)
    quads = np.asarray(mesh.faces, np.int64)
    H, Q = len(hexes), len(quads)
    E, F = topo.n_edges, topo.n_faces
    en, fn, fe = topo.edge_nodes, topo.face_nodes, topo.face_edges
    hex_e, hex_f = topo.hex_e, topo.hex_f
    # contiguous columns: every per-hex column below is then a plain 1-D array
    hT, heT, hfT = (np.ascontiguousarray(x.T) for x in (hexes, hex_e, hex_f))
    en0 = np.ascontiguousarray(en[:, 0])
    fe_c = [np.ascontiguousarray(fe[:, k]) for k in range(fe.shape[1])]
    fn_c = [np.ascontiguousarray(fn[:, k]) for k in range(4)]
    c0 = n + E + F
    big = max(c0 + H, 2 * E + 4 * F + 6 * H, 4 * F + 12 * H)
    idt = np.int32 if big < 2 ** 31 - 1 else np.int64
    new_pts = np.empty((c0 + H, 3))
    new_pts[:n] = pts
    new_pts[n:n + E] = 0.5 * (pts[en[:, 0]] + pts[en[:, 1]])
    new_pts[n + E:c0] = 0.25 * (pts[fn[:, 0]] + pts[fn[:, 1]] + pts[fn[:, 2]] + pts[fn[:, 3]])
    cen = new_pts[c0:]  # barycentres corner by corner: no (H, 8, 3) temporary
    np.copyto(cen, pts[hT[0]])
    for c in range(1, 8):
        cen += pts[hT[c]]
    cen *= 0.125
    hid = np.arange(H, dtype=np.int64)

    # children: the 3x3x3 lattice of each hex
    lat = np.empty((H, 27), np.int64)  # the children's vertex ids: int64 as VolumeMesh keeps them (no copy)
    keys = []
    for i in range(3):
        for j in range(3):
            for k in range(3):
                lp = (i, j, k)
                mid = sum(1 for x in lp if x == 1)
                col = len(keys)
                keys.append(lp)
                if mid == 3:
                    lat[:, col] = c0 + hid
                elif mid == 2:
                    ax = next(a for a in range(3) if lp[a] != 1)
                    corners = set(np.flatnonzero(_HEX_PARAM[:, ax] == lp[ax] // 2).tolist())
                    lf = next(f for f in range(6) if set(_HEX_FACES[f]) == corners)
                    lat[:, col] = n + E + hfT[lf]
                elif mid == 1:
                    ax = next(a for a in range(3) if lp[a] == 1)
                    a_ = list(lp); a_[ax] = 0
                    b_ = list(lp); b_[ax] = 2
                    le = _local_edge(_corner_of(np.array(a_) // 2, _HEX_PARAM), _corner_of(np.array(b_) // 2, _HEX_PARAM))
                    lat[:, col] = n + heT[le]
                else:
                    lat[:, col] = hT[_corner_of(np.array(lp) // 2, _HEX_PARAM)]
    pos = {kk: i for i, kk in enumerate(keys)}
    sel = np.array([[pos[(ci + di, cj + dj, ck + dk)] for (di, dj, dk) in _HEX_PARAM]
                    for (ci, cj, ck) in _HEX_PARAM]).ravel()
    children = lat[:, sel].reshape(-1, 8)
    del lat

    # spoke index k of (face, edge) pairs used below, per local face and local edge of it
    def spoke(f_ids, e_ids):
        return 2 * E + 4 * f_ids + _position_cols(fe_c, f_ids, e_ids)

    # each distinct (class, parent edge/face, corner) column is computed once
    # (24 halves, 24 spokes, 6 inner edges; 24 quarters, 12 inner faces per hex)
    cache: dict = {}

    def edge_col(cls, p1, p2):
        key = ("e", cls, p1, p2)
        if key not in cache:
            if cls == "a":
                e = heT[p1]
                cache[key] = 2 * e + (hT[p2] != en0[e])
            elif cls == "b":
                cache[key] = spoke(hfT[p2], heT[p1])
            else:
                cache[key] = 2 * E + 4 * F + 6 * hid + p1
        return cache[key]

    def face_col(cls, p1, p2):
        key = ("f", cls, p1, p2)
        if key not in cache:
            if cls == "a":
                f = hfT[p1]
                cache[key] = 4 * f + _position_cols(fn_c, f, hT[p2])
            else:
                cache[key] = 4 * F + 12 * hid + p1
        return cache[key]

    # distinct columns stacked once, then one row-wise gather into the children's layout
    def children_of(table, column):
        keys = list(dict.fromkeys(t for row in table for t in row))
        U = np.empty((H, len(keys)), idt)
        for i, t in enumerate(keys):
            U[:, i] = column(*t)
        pos = {t: i for i, t in enumerate(keys)}
        return np.take(U, [pos[t] for row in table for t in row], axis=1)  # contiguous (U[:, list] is not)

    rbs_edges, rbs_faces = _rbs_tables()  # built on first use (30 ms: not at import)
    child_e = children_of(rbs_edges, edge_col)
    child_f = children_of(rbs_faces, face_col)

    # new edges: halves (2E), spokes (4F), inner (6H) — endpoints sorted by construction
    fid = np.arange(F, dtype=np.int64)
    edge_nodes = np.empty((2 * E + 4 * F + 6 * H, 2), idt)
    eid = np.arange(E, dtype=np.int64)
    edge_nodes[0:2 * E:2] = np.stack([en[:, 0], n + eid], axis=1)
    edge_nodes[1:2 * E:2] = np.stack([en[:, 1], n + eid], axis=1)
    edge_nodes[2 * E:2 * E + 4 * F] = np.stack([n + fe, np.broadcast_to((n + E + fid)[:, None], (F, 4))], axis=2).reshape(-1, 2)
    edge_nodes[2 * E + 4 * F:] = np.stack([n + E + hex_f, np.broadcast_to((c0 + hid)[:, None], (H, 6))], axis=2).reshape(-1, 2)

    # new faces: quarters (4F) and inner (12H), cyclic nodes and their edges
    face_nodes = np.empty((4 * F + 12 * H, 4), idt)
    face_edges = np.empty((4 * F + 12 * H, 4), idt) if not last else np.empty((4 * F + 12 * H, 0), idt)
    qn = face_nodes[:4 * F].reshape(F, 4, 4)
    qe = None if last else face_edges[:4 * F].reshape(F, 4, 4)
    for p in range(4):
        pm = (p - 1) % 4
        v = fn[:, p]
        qn[:, p] = np.stack([v, n + fe[:, p], n + E + fid, n + fe[:, pm]], axis=1)
        if last:
            continue
        qe[:, p] = np.stack([2 * fe[:, p] + (v != en[fe[:, p], 0]), 2 * E + 4 * fid + p,
                             2 * E + 4 * fid + pm, 2 * fe[:, pm] + (v != en[fe[:, pm], 0])], axis=1)
    inn = face_nodes[4 * F:].reshape(H, 12, 4)
    ine = None if last else face_edges[4 * F:].reshape(H, 12, 4)
    for le in range(12):
        f1, f2 = _EDGE_FACES[le]
        e = heT[le]
        inn[:, le] = np.stack([n + e, n + E + hfT[f1], c0 + hid, n + E + hfT[f2]], axis=1)
        if last:
            continue
        ine[:, le] = np.stack([edge_col("b", le, f1), 2 * E + 4 * F + 6 * hid + f1,
                               2 * E + 4 * F + 6 * hid + f2, edge_col("b", le, f2)], axis=1)
    del cache

    # boundary quads: 4 children each, in the quad's own orientation
    qf = topo.quad_f
    qedge = topo.quad_e
    qchildren = np.empty((Q, 4, 4), np.int64)
    qchild_e = np.empty((Q, 4, 4), idt)
    qchild_f = np.empty((Q, 4), idt)
    for i in range(4):
        im = (i - 1) % 4
        v = quads[:, i]
        qchildren[:, i] = np.stack([v, n + qedge[:, i], n + E + qf, n + qedge[:, im]], axis=1)
        qchild_e[:, i] = np.stack([2 * qedge[:, i] + (v != en[qedge[:, i], 0]), spoke(qf, qedge[:, i]),
                                   spoke(qf, qedge[:, im]), 2 * qedge[:, im] + (v != en[qedge[:, im], 0])], axis=1)
        qchild_f[:, i] = 4 * qf + _position_cols(fn_c, qf, v)

    point_data = _interp_point_data(mesh.point_data, [(en, None), (fn, None), (hexes, None)], n)
    vt = None if mesh.volume_tags is None else np.repeat(mesh.volume_tags, 8)
    ft = None if mesh.face_tags is None else np.repeat(mesh.face_tags, 4)
    cell_data = {k: np.repeat(v, 8, axis=0) for k, v in mesh.cell_data.items() if len(v) == H}
    face_data = {k: np.repeat(v, 4, axis=0) for k, v in mesh.face_data.items() if len(v) == Q}
    out = VolumeMesh(new_pts, children, "hexahedron", vt, qchildren.reshape(-1, 4), ft, point_data, cell_data,
                     face_data, dict(mesh.field_data), mesh.tags_source)
    topo2 = HexTopology(child_e.reshape(-1, 12), child_f.reshape(-1, 6), qchild_e.reshape(-1, 4),
                        qchild_f.reshape(-1), edge_nodes, face_nodes, face_edges)
    return out, topo2


def _sort4(a, b, c, d):
    """Column-wise sort of four equal-length arrays (a 5-comparator network)."""
    a, b = np.minimum(a, b), np.maximum(a, b)
    c, d = np.minimum(c, d), np.maximum(c, d)
    a, c = np.minimum(a, c), np.maximum(a, c)
    b, d = np.minimum(b, d), np.maximum(b, d)
    b, c = np.minimum(b, c), np.maximum(b, c)
    return a, b, c, d


def hex_topology_problems(mesh: VolumeMesh, topo: HexTopology, chunk: int = 1_000_000) -> list[str]:
    """Exact O(n) conformity check of a hex mesh against its carried topology: every
    hexahedron's edges and faces have the vertices their ids name, so hexes that share
    an id share that face exactly; no face in more than two hexahedra; every boundary
    quad is the face of exactly one hexahedron.  Works in chunks (bounded memory)."""
    out = []
    hexes = mesh.cells
    bad_e = bad_f = False
    en0, en1 = topo.edge_nodes[:, 0], topo.edge_nodes[:, 1]  # sorted pairs
    fn = [topo.face_nodes[:, k] for k in range(4)]
    for a in range(0, len(hexes), chunk):  # chunks of a million hexes, column by column
        h = np.ascontiguousarray(hexes[a:a + chunk].T)  # (8, m): contiguous columns
        he = np.ascontiguousarray(topo.hex_e[a:a + chunk].T)
        for k, (i, j) in enumerate(_HEX_EDGES):
            e = he[k]
            lo, hi = np.minimum(h[i], h[j]), np.maximum(h[i], h[j])
            bad_e = bad_e or not (np.array_equal(en0[e], lo) and np.array_equal(en1[e], hi))
        hf = np.ascontiguousarray(topo.hex_f[a:a + chunk].T)
        for k, face in enumerate(_HEX_FACES):
            f = hf[k]
            got = _sort4(h[face[0]], h[face[1]], h[face[2]], h[face[3]])
            want = _sort4(*(x[f] for x in fn))
            bad_f = bad_f or not all(np.array_equal(g, w) for g, w in zip(got, want))
    if bad_e:
        out.append("inconsistent hexahedron edges")
    if bad_f:
        out.append("inconsistent hexahedron faces")
    use = np.bincount(topo.hex_f.ravel(), minlength=topo.n_faces)
    if (use > 2).any():
        out.append(f"non-conforming: {int((use > 2).sum())} faces shared by more than two hexahedra")
    if mesh.n_faces:
        q, f = mesh.faces, topo.quad_f
        got, want = _sort4(*(q[:, k] for k in range(4))), _sort4(*(x[f] for x in fn))
        if not all(np.array_equal(g, w) for g, w in zip(got, want)):
            out.append("boundary quads do not match their faces")
        elif (use[topo.quad_f] != 1).any():
            out.append(f"{int((use[topo.quad_f] != 1).sum())} boundary quads are not the face of exactly one hexahedron")
    return out


# ----------------------------------------------------------------- hex checks

_GAUSS = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def hex_volumes(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Exact volume of trilinear hexahedra (2×2×2 Gauss quadrature of det J)."""
    p = points[np.asarray(hexes, np.int64)]  # (H, 8, 3)
    s = 2.0 * _HEX_PARAM - 1.0  # corner signs in [-1, 1]^3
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
    return np.asarray(hexes, np.int64)[:, _HEX_FACES].reshape(-1, 4)


def _quad_keys(a, b, c, d):
    """(int64 key of the three smallest ids, the largest id) of each quad (a, b, c, d)."""
    a, b, c, d = _sort4(a, b, c, d)
    key = a.astype(np.int64) << (2 * _KEY_BITS)
    key |= b.astype(np.int64) << _KEY_BITS
    key |= c
    return key, d


def _hex_mesh_problems_keyed(mesh: VolumeMesh) -> list[str] | None:
    """``hex_mesh_problems`` by one argsort of packed int64 face keys (vertex ids
    < 2**21).  None when two different faces share their three smallest vertices
    (then the exact row sort decides)."""
    h = np.ascontiguousarray(mesh.cells.T)
    kd = [_quad_keys(*(h[v] for v in face)) for face in _HEX_FACES]
    key = np.concatenate([k for k, _ in kd])
    dd = np.concatenate([d for _, d in kd])
    del kd
    order = np.argsort(key)
    key, dd = key[order], dd[order]
    del order
    first = np.empty(len(key), bool)
    first[0] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    if np.any((dd[1:] != dd[:-1]) & ~first[1:]):
        return None
    starts = np.flatnonzero(first)
    counts = np.diff(np.append(starts, len(key)))
    u, ud = key[starts], dd[starts]
    out = []
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two hexahedra")
    if mesh.n_faces:
        q = mesh.faces
        qk, qd = _quad_keys(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        i = np.searchsorted(u, qk)
        i[i == len(u)] = 0
        orphan = ~((u[i] == qk) & (ud[i] == qd))
        if orphan.any():
            out.append(f"{int(orphan.sum())} boundary quads are not a face of any hexahedron")
    return out


def hex_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a hexahedral mesh: every face shared by at most two hexes,
    faces shared by two traversed in opposite directions, and every boundary quad
    a face of some hexahedron."""
    if _keys_fit(mesh.n_points):
        out = _hex_mesh_problems_keyed(mesh)
        if out is not None:
            return out
    out = []
    hf = hex_faces(mesh.cells)
    n_f, inv, _ = unique_rows(np.sort(hf, axis=1))
    counts = np.bincount(inv, minlength=n_f)
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two hexahedra")
    if mesh.n_faces:
        allf = np.concatenate([np.sort(hf, axis=1), np.sort(mesh.faces, axis=1)])
        n_all, inv2, _ = unique_rows(allf)
        is_hex_face = np.zeros(n_all, bool)
        is_hex_face[inv2[:len(hf)]] = True
        orphan = ~is_hex_face[inv2[len(hf):]]
        if orphan.any():
            out.append(f"{int(orphan.sum())} boundary quads are not a face of any hexahedron")
    return out


def _tet_mesh_problems_keyed(mesh: VolumeMesh) -> list[str]:
    """``tet_mesh_problems`` by one sort of packed int64 face keys (same checks)."""
    from . import topology

    out = []
    u, counts = tet_face_groups(mesh)
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two tetrahedra")
    bnd = u[counts == 1]
    if len(bnd):
        info = topology.edge_info(_decode_keys(bnd))
        if (info.counts == 1).any():
            out.append(f"hanging nodes: the boundary of the tetrahedra has {int((info.counts == 1).sum())} open edges")
    if mesh.n_faces:
        f = mesh.faces
        orphan = ~_in_sorted(_tri_keys(f[:, 0], f[:, 1], f[:, 2]), u)
        if orphan.any():
            out.append(f"{int(orphan.sum())} tagged triangles are not a face of any tetrahedron")
    return out


def tet_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a tetrahedral mesh beyond ``validate``: no face in more than two
    tets (validate checks that), no hanging nodes (every boundary face of the tets is
    closed up, i.e. the boundary surface has no boundary edges), and every tagged
    face a face of some tetrahedron."""
    from . import topology

    if _keys_fit(mesh.n_points):
        return _tet_mesh_problems_keyed(mesh)
    out = []
    tf = np.sort(np.asarray(mesh.cells, np.int64)[:, _TET_FACES].reshape(-1, 3), axis=1)
    n_tf, inv_tf, first_tf = unique_rows(tf)
    counts = np.bincount(inv_tf, minlength=n_tf)
    bnd = tf[first_tf[counts == 1]]
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two tetrahedra")
    if len(bnd):
        info = topology.edge_info(bnd)
        if (info.counts == 1).any():
            out.append(f"hanging nodes: the boundary of the tetrahedra has {int((info.counts == 1).sum())} open edges")
        if (info.counts > 2).any():
            # a pinch (two parts touching along an edge) is legal; only report it
            pass
    if mesh.n_faces:
        allf = np.concatenate([tf, np.sort(mesh.faces, axis=1)])
        n_all, inv, _ = unique_rows(allf)
        is_tet_face = np.zeros(n_all, bool)
        is_tet_face[inv[:len(tf)]] = True
        orphan = ~is_tet_face[inv[len(tf):]]
        if orphan.any():
            out.append(f"{int(orphan.sum())} tagged triangles are not a face of any tetrahedron")
    return out


def ensure_volume_ok(mesh: VolumeMesh, path=None) -> None:
    """Refuse a result that is not conforming (raise MeshError, exit 2)."""
    probs = tet_mesh_problems(mesh) if mesh.cell_type == "tetra" else hex_mesh_problems(mesh)
    if probs:
        from .errors import OutputRefused

        raise OutputRefused(f"result not written: {probs[0]}", path)


VOLUME_OUTPUT_REQUIREMENTS = ("no_inverted", "no_degenerate", "conforming", "tagged")


# ----------------------------------------------------------------- regions of a closed surface


def surface_regions(s: Surface):
    """Closed components of a surface and their nesting.

    Returns (labels per triangle, n components, parent per component (-1 for
    outermost), depth per component).  A component is inside another when the
    winding number of the other at one of its triangle centroids is > 1/2.
    """
    from . import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    parent = np.full(n, -1, np.int64)
    depth = np.zeros(n, np.int64)
    if n == 1:
        return lab, n, parent, depth
    import igl

    first = np.array([int(np.flatnonzero(lab == c)[0]) for c in range(n)])  # loop over components
    probe = s.points[s.triangles[first]].mean(axis=1)
    inside = np.zeros((n, n), bool)  # inside[i, j]: component j lies inside component i
    V = np.ascontiguousarray(s.points, np.float64)
    for i in range(n):
        F = np.ascontiguousarray(s.triangles[lab == i], np.int64)
        w = np.asarray(igl.winding_number(V, F, np.ascontiguousarray(probe, np.float64))).reshape(-1)
        inside[i] = np.abs(w) > 0.5
        inside[i, i] = False
    depth = inside.sum(axis=0)
    for j in range(n):
        cands = np.flatnonzero(inside[:, j])
        if len(cands):
            parent[j] = int(cands[np.argmax(depth[cands])])
    return lab, n, parent, depth


def size_background(points: np.ndarray, values: np.ndarray):
    """A background tetrahedral mesh carrying per-point sizes: the Delaunay
    tetrahedralisation of the surface points, so the surface size is interpolated
    linearly inside the volume (as TetGen interpolates a surface metric)."""
    from scipy.spatial import Delaunay

    tri = Delaunay(points, qhull_options="Qbb Qc Qz Q12")
    tets = np.asarray(tri.simplices, np.int64)
    return points, tets, np.asarray(values, np.float64)


# ----------------------------------------------------------------- conforming engine (gmsh)


#: ``conforming_tetmesh`` lets HXT interpolate the surface's own sizes when the size
#: array asks, at 90% of the surface vertices, for within this factor of the mean length
#: of the vertex's surface edges (a surface remeshed to the size array, as in the
#: pipelines): the same linear field, 8x faster than a background view
SURFACE_SIZE_MATCH = 1.3


def surface_realises_sizes(s: Surface, values: np.ndarray, factor: float = SURFACE_SIZE_MATCH) -> bool:
    """Whether the surface's edges already have the per-point sizes ``values``: at 90%
    of the vertices, values / (mean length of the vertex's edges) is within
    [1/factor, factor]."""
    t = np.asarray(s.triangles, np.int64)
    if len(t) == 0:
        return False
    a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
    d = s.points[a] - s.points[b]
    length = np.sqrt((d * d).sum(1))
    n = s.n_points
    total = np.bincount(a, length, n) + np.bincount(b, length, n)
    count = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    used = count > 0
    ratio = np.asarray(values, np.float64)[used] / (total[used] / count[used])
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = np.abs(np.log(ratio))
    return bool(np.all(np.isfinite(spread)) and np.percentile(spread, 90) <= np.log(factor))


def _gmsh_session():
    import gmsh

    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.Verbosity", 1)
    return gmsh


def conforming_tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
                       volume_tag: int = 1, optimize: bool = True, algorithm: str = "hxt",
                       threads: int = 1, size_field: str = "auto") -> VolumeMesh:
    """Tetrahedra inside a closed, manifold, non-self-intersecting surface, keeping
    every input triangle exactly (gmsh discrete entities + background size field).

    ``size``: constant target edge length; ``size_values``: per-point sizes on the
    surface, interpolated linearly inside; neither: sizes from the surface edges.
    ``size_field`` for ``size_values``: "background" (a gmsh view on the Delaunay
    tetrahedra of the surface points), "surface" (HXT interpolates the surface's own
    edge lengths: the same linear field when the surface was remeshed to the sizes,
    8x faster at 1M tetrahedra) or "auto" (surface when ``surface_realises_sizes``).
    Each closed region (outermost components and the space between a component
    and the ones nested directly inside it) gets its own volume tag
    ``volume_tag``, ``volume_tag + 1``, ...
    """
    tags = s.with_tags_or(1)
    lab, n_comp, parent, depth = surface_regions(s)
    gmsh = _gmsh_session()
    try:
        gmsh.model.add("cardiomesh")
        n = s.n_points
        loops = []
        first_entity = None
        ent = 0
        for c in range(n_comp):  # loop over closed components (few)
            surfs = []
            in_c = lab == c
            for t in np.unique(tags[in_c]):
                ent += 1
                e = gmsh.model.addDiscreteEntity(2, ent)
                if first_entity is None:
                    first_entity = e
                    gmsh.model.mesh.addNodes(2, e, np.arange(1, n + 1, dtype=np.uint64),
                                             np.ascontiguousarray(s.points, np.float64).ravel())
                tri = s.triangles[in_c & (tags == t)]
                gmsh.model.mesh.addElementsByType(e, 2, [], (tri + 1).astype(np.uint64).ravel())
                surfs.append(e)
            loops.append(gmsh.model.geo.addSurfaceLoop(surfs))
        vol_of_region = []
        for c in range(n_comp):
            children = [loops[j] for j in np.flatnonzero(parent == c)]
            vol_of_region.append(gmsh.model.geo.addVolume([loops[c]] + children))
        gmsh.model.geo.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        view = None
        if size is not None:
            f = gmsh.model.mesh.field.add("MathEval")
            gmsh.model.mesh.field.setString(f, "F", repr(float(size)))
            gmsh.model.mesh.field.setAsBackgroundMesh(f)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
            gmsh.option.setNumber("Mesh.MeshSizeMax", float(size))
        elif size_values is not None and (size_field == "surface" or (
                size_field == "auto" and surface_realises_sizes(s, size_values))):
            # measured on a 61k-triangle biv-wall, 270k tetrahedra, 1 thread: 6.7 s
            # (the background view: 55.9 s; a constant size: 8.0 s)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
            gmsh.option.setNumber("Mesh.MeshSizeMax", float(np.max(size_values)))
        elif size_values is not None:
            bp, bt, bv = size_background(s.points, size_values)
            view = gmsh.view.add("size")
            # list-based scalar tetrahedra: x1..x4, y1..y4, z1..z4, v1..v4 per element
            data = np.concatenate([bp[bt].transpose(0, 2, 1).reshape(-1, 12), bv[bt]], axis=1)
            gmsh.view.addListData(view, "SS", len(bt), np.ascontiguousarray(data).ravel())
            f = gmsh.model.mesh.field.add("PostView")
            gmsh.model.mesh.field.setNumber(f, "ViewTag", view)
            gmsh.model.mesh.field.setAsBackgroundMesh(f)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
            gmsh.option.setNumber("Mesh.MeshSizeMax", float(np.max(size_values)))
        else:
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("General.NumThreads", int(threads))
        gmsh.option.setNumber("Mesh.Algorithm3D", 10 if algorithm == "hxt" else 1)
        gmsh.option.setNumber("Mesh.Optimize", 1 if optimize else 0)
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:
            if algorithm != "hxt":
                raise MeshError(f"gmsh could not mesh the volume ({' '.join(str(exc).split())[:160]})",
                                hint="try --engine tetwild") from None
            gmsh.model.mesh.clear([(3, v) for v in vol_of_region])
            gmsh.option.setNumber("Mesh.Algorithm3D", 1)
            try:
                gmsh.model.mesh.generate(3)
            except Exception as exc2:
                raise MeshError(f"gmsh could not mesh the volume ({' '.join(str(exc2).split())[:160]})",
                                hint="try --engine tetwild") from None
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        node_tags = np.asarray(node_tags, np.int64)
        coords = np.asarray(coords, np.float64).reshape(-1, 3)
        cells, vtags = [], []
        for r, v in enumerate(vol_of_region):
            et, en = gmsh.model.mesh.getElementsByType(4, v)
            cells.append(np.asarray(en, np.int64).reshape(-1, 4))
            vtags.append(np.full(len(et), volume_tag + r, np.int32))
    finally:
        gmsh.finalize()
    # surface nodes keep their ids 0..n-1 (tags 1..n); new interior nodes follow
    order = np.argsort(node_tags)
    node_tags, coords = node_tags[order], coords[order]
    if len(node_tags) < n or not np.array_equal(node_tags[:n], np.arange(1, n + 1)):
        raise MeshError("gmsh changed the surface nodes", hint="try --engine tetwild")
    remap = np.full(int(node_tags.max()) + 1, -1, np.int64)
    remap[node_tags] = np.arange(len(node_tags))
    tets = remap[np.concatenate(cells)]
    if len(tets) == 0:
        raise MeshError("gmsh produced no tetrahedra", hint="check the surface with 'cardiomesh check', or try --engine tetwild")
    pts = coords.copy()
    pts[:n] = s.points  # bit-exact surface
    vol = _signed6(pts, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    out = VolumeMesh(pts, tets, "tetra", np.concatenate(vtags), s.triangles.copy(), tags.copy(),
                     tags_source=s.tags_source)
    _carry_surface_point_data(s, out)
    _check_surface_kept(out, s)
    return out


def _signed6(points, tets):
    """6 × signed volume of each tetrahedron (component arithmetic: no big temporaries)."""
    p0 = points[tets[:, 0]]
    a = points[tets[:, 1]] - p0
    b = points[tets[:, 2]] - p0
    c = points[tets[:, 3]] - p0
    return (a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1]) + a[:, 1] * (b[:, 2] * c[:, 0] - b[:, 0] * c[:, 2])
            + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0]))


def _carry_surface_point_data(s: Surface, out: VolumeMesh) -> None:
    """Point arrays of the surface: exact on its vertices; the new interior points
    take the value of the nearest surface vertex."""
    if not s.point_data:
        return
    from scipy.spatial import cKDTree

    n = s.n_points
    extra = out.points[n:]
    if len(extra):
        _, nearest = cKDTree(s.points).query(extra)
    for k, v in s.point_data.items():
        v = np.asarray(v)
        if len(v) != n:
            continue
        out.point_data[k] = np.concatenate([v, v[nearest]]) if len(extra) else v.copy()


def _check_surface_kept(out: VolumeMesh, s: Surface) -> None:
    """Every input triangle is a face of the tetrahedra and the tets' boundary is made
    of input triangles only (the surface was kept exactly).  One sort of all faces."""
    if _keys_fit(out.n_points):
        u, counts = tet_face_groups(out)  # distinct tet faces, sorted, and their use
        t = s.triangles
        sk = np.sort(_tri_keys(t[:, 0], t[:, 1], t[:, 2]))
        missing = int((~_in_sorted(sk, u)).sum())
        foreign = int((~_in_sorted(u[counts == 1], sk)).sum())
        if missing or foreign:
            raise MeshError(f"the volume mesh does not keep the surface ({missing} input triangles "
                            f"missing, {foreign} boundary faces not in the input)",
                            hint="try --engine tetwild")
        return
    tf = np.sort(out.cells[:, _TET_FACES].reshape(-1, 3), axis=1)
    st = np.sort(s.triangles, axis=1)
    n_all, inv, _ = unique_rows(np.concatenate([tf, st]))
    in_tets = np.bincount(inv[:len(tf)], minlength=n_all)
    in_surf = np.bincount(inv[len(tf):], minlength=n_all)
    missing = int((in_tets[inv[len(tf):]] == 0).sum())
    foreign = int(((in_tets == 1) & (in_surf == 0)).sum())
    if missing or foreign:
        raise MeshError(f"the volume mesh does not keep the surface ({missing} input triangles "
                        f"missing, {foreign} boundary faces not in the input)",
                        hint="try --engine tetwild")


# ----------------------------------------------------------------- robust engine (fTetWild)


def region_faces(tets: np.ndarray, vtags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary faces (in one tet) and interfaces between volume tags (each once,
    oriented outward from the tet with the smaller volume tag).  Returns (faces, owner tet)."""
    f = tets[:, [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2]].reshape(-1, 3)
    owner = np.repeat(np.arange(len(tets)), 4)
    n_f, inv, _ = unique_rows(np.sort(f, axis=1))
    counts = np.bincount(inv, minlength=n_f)
    tag_of = vtags[owner]
    # per face group: min and max volume tag
    tmin = np.full(n_f, np.iinfo(np.int64).max)
    tmax = np.full(n_f, np.iinfo(np.int64).min)
    np.minimum.at(tmin, inv, tag_of)
    np.maximum.at(tmax, inv, tag_of)
    boundary = counts[inv] == 1
    interface = (counts[inv] == 2) & (tmin[inv] != tmax[inv]) & (tag_of == tmin[inv])
    keep = boundary | interface
    return f[keep], owner[keep]


def transfer_face_tags(points: np.ndarray, faces: np.ndarray, s: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Tag of the closest input triangle to each face barycentre (libigl AABB).
    Returns (tags, distance of each barycentre to the input surface)."""
    import igl

    bary = points[faces].mean(axis=1)
    sqd, idx, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(bary, np.float64),
                                                  np.ascontiguousarray(s.points, np.float64),
                                                  np.ascontiguousarray(s.triangles, np.int64))
    idx = np.asarray(idx, np.int64).reshape(-1)
    return s.with_tags_or(1)[idx], np.sqrt(np.asarray(sqd).reshape(-1))


def tag_areas(points: np.ndarray, faces: np.ndarray, tags: np.ndarray) -> dict[int, float]:
    from . import topology

    a = topology.triangle_areas(points, faces)
    u, inv = np.unique(tags, return_inverse=True)
    return {int(t): float(v) for t, v in zip(u, np.bincount(inv, weights=a))}


def tetwild_tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
                    volume_tag: int = 1, optimize: bool = True, threads: int = 1,
                    max_opt_iter: int = 80, epsilon: float = 1e-3) -> VolumeMesh:
    """Tetrahedra of an imperfect closed surface with fTetWild (robust to holes,
    self-intersections and duplicates; the surface is not kept exactly).  The
    surface tags are transferred to the boundary faces from the closest input
    triangle; nested regions are told apart by winding numbers."""
    import pytetwild

    from . import topology

    kw = dict(optimize=bool(optimize or size_values is not None), quiet=True, num_threads=int(threads),
              num_opt_iter=int(max_opt_iter), epsilon=float(epsilon))
    if size is not None:
        kw["edge_length_abs"] = float(size)
    elif size_values is not None:
        bp, bt, bv = size_background(s.points, size_values)
        kw.update(edge_length_abs=float(np.median(size_values)), bg_vertices=np.ascontiguousarray(bp, np.float64),
                  bg_tets=np.ascontiguousarray(bt, np.int32), bg_values=np.ascontiguousarray(bv, np.float64))
    else:
        kw["edge_length_abs"] = float(np.mean(_surface_edge_lengths(s)))
    import os
    import tempfile

    cwd = os.getcwd()
    try:
        # fTetWild writes __tracked_surface.stl into the working folder: run it in a scratch one
        with tempfile.TemporaryDirectory(prefix="cardiomesh-tetwild-") as scratch:
            os.chdir(scratch)
            try:
                V, T = pytetwild.tetrahedralize(np.ascontiguousarray(s.points, np.float64),
                                                np.ascontiguousarray(s.triangles, np.int32), **kw)
            finally:
                os.chdir(cwd)
    except Exception as exc:
        raise MeshError(f"fTetWild failed ({' '.join(str(exc).split())[:160]})") from None
    V = np.asarray(V, np.float64)
    T = np.asarray(T, np.int64).reshape(-1, 4)
    if len(T) == 0:
        raise MeshError("fTetWild produced no tetrahedra (is the surface closed around a volume?)")
    neg = _signed6(V, T) < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    # volume tags: the region = the deepest closed component containing the tet
    lab, n_comp, parent, depth = surface_regions(s)
    vt = np.zeros(len(T), np.int64)
    if n_comp > 1:
        import igl

        bary = np.ascontiguousarray(V[T].mean(axis=1), np.float64)
        best = np.full(len(T), -1, np.int64)
        best_depth = np.full(len(T), -1, np.int64)
        for c in range(n_comp):  # loop over components (few)
            F = np.ascontiguousarray(s.triangles[lab == c], np.int64)
            w = np.abs(np.asarray(igl.fast_winding_number(np.ascontiguousarray(s.points, np.float64), F, bary)).reshape(-1))
            hit = (w > 0.5) & (depth[c] > best_depth)
            best[hit], best_depth[hit] = c, depth[c]
        vt = np.maximum(best, 0)
    vtags = (volume_tag + vt).astype(np.int32)
    used = np.unique(T)
    remap = np.full(len(V), -1, np.int64)
    remap[used] = np.arange(len(used))
    V, T = V[used], remap[T]
    faces, _ = region_faces(T, vtags)
    ftags, dist = transfer_face_tags(V, faces, s)
    out = VolumeMesh(V, T, "tetra", vtags, faces, ftags, tags_source=s.tags_source)
    out.field_data["_tag_transfer_max_distance"] = float(dist.max()) if len(dist) else 0.0
    return out


def _surface_edge_lengths(s: Surface) -> np.ndarray:
    from .topology import edge_info

    e = edge_info(s.triangles).edges
    return np.linalg.norm(s.points[e[:, 0]] - s.points[e[:, 1]], axis=1)


def compare_tag_areas(s: Surface, m: VolumeMesh) -> dict[int, tuple[float, float]]:
    """Per surface tag: (input area, area on the volume mesh's tagged faces)."""
    a_in = tag_areas(s.points, s.triangles, s.with_tags_or(1))
    a_out = tag_areas(m.points, m.faces, m.face_tags) if m.n_faces else {}
    return {t: (a, a_out.get(t, 0.0)) for t, a in a_in.items()}


CONFORMING_REQUIREMENTS = ("finite", "no_degenerate", "closed", "manifold", "no_self_intersections")


#: default largest relative change of a surface tag's area through tetmesh
TAG_AREA_TOLERANCE = 0.02


def tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
            engine: str = "auto", volume_tag: int | None = None, optimize: bool = True,
            threads: int = 1, area_tolerance: float | None = TAG_AREA_TOLERANCE, repair: bool = True,
            **tetwild_options) -> tuple[VolumeMesh, str, list[str]]:
    """Tetrahedral mesh of a closed tagged surface.  Returns (mesh, engine used, notes).

    ``auto`` uses the conforming engine when the surface is closed, manifold and free
    of self-intersections; otherwise it first repairs what can be repaired
    (``cardiomesh_cli.repair``, when ``repair``) and meshes the repaired surface with
    the conforming engine (seconds, the repaired surface kept exactly), and falls
    back to fTetWild (slow, the surface re-made) only when repair cannot fix it; the
    notes say which and why.  Every input tag must then be found on the boundary
    with an area within ``area_tolerance`` (relative; None: only report) of the
    input's, else MeshError (exit 2) and nothing is written."""
    from .validate import failures

    if engine not in ("auto", "conforming", "tetwild"):
        raise InputError(f"unknown engine {engine!r}", hint="auto, conforming or tetwild")
    if size is not None and size <= 0:
        raise InputError(f"--size must be positive (got {size})")
    if size_values is not None and not np.all(size_values > 0):
        raise InputError("the size array must be positive everywhere")
    if volume_tag is None:
        volume_tag = int(s.tags.max()) + 1 if s.tags is not None and len(s.tags) else 1
    notes = []
    problems = failures(s, CONFORMING_REQUIREMENTS)
    src = s
    if engine == "auto":
        if not problems:
            engine = "conforming"
            notes.append("engine: conforming (gmsh; the surface is kept exactly)")
        else:
            left = problems
            if repair:
                from .repair import repair_surface

                from . import console

                with console.step("repairing the surface first"):
                    fixed, report = repair_surface(s)
                left = report.unfixed + failures(fixed, CONFORMING_REQUIREMENTS)
                if not left:
                    src, engine = fixed, "conforming"
                    notes.append(f"engine: conforming after repair (the input had: {problems[0]}; repair: "
                                 + "; ".join(report.changes) + ")")
                    if size_values is not None and fixed.n_points != s.n_points:
                        from .remesh import _interpolate_point_data

                        size_values = _interpolate_point_data(
                            Surface(s.points, s.triangles, None, {"h": size_values}), fixed.points)["h"]
            if engine == "auto":
                engine = "tetwild"
                notes.append(f"engine: tetwild (fTetWild; the surface is not kept: {problems[0]}"
                             + (f"; repair cannot fix: {left[0]}" if repair else "") + ")")
    elif engine == "conforming" and problems:
        raise MeshError(f"the conforming engine needs a closed, manifold, non-self-intersecting surface: {problems[0]}",
                        hint="repair it ('cardiomesh repair'), or use --engine auto or tetwild")
    from .console import advance

    if engine == "conforming":
        advance(stage="gmsh (conforming)")
        m = conforming_tetmesh(src, size, size_values, volume_tag, optimize, threads=threads)
    else:
        advance(stage="fTetWild")
        m = tetwild_tetmesh(src, size, size_values, volume_tag, optimize, threads, **tetwild_options)
    worst = None
    for t, (a_in, a_out) in compare_tag_areas(s, m).items():
        if a_out == 0:
            raise MeshError(f"tag {t} was lost by {engine} (no boundary face is closest to it)",
                            hint="use a smaller --size")
        rel = (a_out - a_in) / a_in
        if engine == "tetwild" or src is not s:
            notes.append(f"tag {t}: area {a_in:.6g} → {a_out:.6g} ({100 * rel:+.2f}%)")
        if worst is None or abs(rel) > abs(worst[1]):
            worst = (t, rel, a_in, a_out)
    if area_tolerance is not None and worst is not None and abs(worst[1]) > area_tolerance:
        t, rel, a_in, a_out = worst
        raise MeshError(f"tag {t} area changed by {100 * rel:+.1f}% through {engine} ({a_in:.4g} → {a_out:.4g}), "
                        f"more than {100 * area_tolerance:g}%; nothing written",
                        hint="accept it with --allow-tag-area-change PCT, or repair the surface first")
    return m, engine, notes


# ----------------------------------------------------------------- local refinement (MMG3D)


def _unique_edges(cells: np.ndarray) -> np.ndarray:
    k = cells.shape[1]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    e = np.sort(cells[:, pairs].reshape(-1, 2), axis=1)
    _, _, first = unique_rows(e)
    return e[first]


def vertex_sizes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Local mesh size at each vertex: mean length of its incident edges."""
    e = _unique_edges(np.asarray(tets, np.int64))
    L = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    n = len(points)
    s = np.bincount(e.ravel(), weights=np.repeat(L, 2), minlength=n)
    c = np.bincount(e.ravel(), minlength=n)
    return np.divide(s, c, out=np.zeros(n), where=c > 0)


def element_sizes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Current size of each tetrahedron: the mean of its six edge lengths."""
    p = points[tets]
    e = p[:, [1, 2, 3, 2, 3, 3]] - p[:, [0, 0, 0, 1, 1, 2]]
    return np.linalg.norm(e, axis=2).mean(axis=1)


def refinement_size(f: np.ndarray, alpha: float, beta: float, minimum: float) -> np.ndarray:
    """h = max(m, α f^β) (paper §2.4.2); f ≤ 0 (inside a signed-distance region) gives m."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        g = alpha * np.power(np.maximum(np.asarray(f, np.float64), 0.0), beta)
    g = np.where(np.isfinite(g), g, np.inf)
    return np.maximum(minimum, g)


def _locate_in_tets(points: np.ndarray, tets: np.ndarray, queries: np.ndarray, k: int = 12):
    """For each query point the tetrahedron containing it (or the nearest candidate)
    and its barycentric coordinates there (used to carry point arrays)."""
    from scipy.spatial import cKDTree

    cent = points[tets].mean(axis=1)
    k = min(k, len(tets))
    _, cand = cKDTree(cent).query(queries, k=k)
    cand = np.asarray(cand).reshape(len(queries), k)
    p = points[tets[cand]]  # (q, k, 4, 3)
    A = (p[:, :, 1:] - p[:, :, :1]).transpose(0, 1, 3, 2)  # (q, k, 3, 3): columns = edges
    rhs = queries[:, None, :] - p[:, :, 0]
    with np.errstate(all="ignore"):
        lam = np.linalg.solve(A + 0.0, rhs[..., None])[..., 0]  # (q, k, 3)
    bary = np.concatenate([1 - lam.sum(-1, keepdims=True), lam], axis=-1)
    bary = np.where(np.isfinite(bary), bary, -np.inf)
    score = bary.min(axis=-1)  # >= 0 inside
    best = np.argmax(score, axis=1)
    rows = np.arange(len(queries))
    b = np.clip(bary[rows, best], 0, None)
    b = b / np.maximum(b.sum(axis=1, keepdims=True), 1e-300)
    return cand[rows, best], b


def refine_mesh(mesh: VolumeMesh, f: np.ndarray, alpha: float, beta: float, minimum: float,
                hausd: float | None = None, hgrad: float | None = None) -> tuple[VolumeMesh, dict]:
    """Local refinement (paper §2.4.2) with MMG3D: target h = max(m, α f^β) per point;
    only tetrahedra whose current size exceeds h are refined — the others are passed
    to MMG as required (kept unchanged).  MMG keeps volume and surface references
    (the tags) natively.  Returns (mesh, report)."""
    import mmgpy

    if mesh.cell_type != "tetra":
        raise InputError("refine needs a tetrahedral mesh")
    if not (alpha > 0 and beta > 0 and minimum > 0):
        raise InputError("--alpha, --beta and --min must be positive")
    pts = mesh.points
    tets = np.asarray(mesh.cells, np.int64)
    h = refinement_size(f, alpha, beta, minimum)
    h_in = vertex_sizes(pts, tets)
    cur = element_sizes(pts, tets)
    refine = cur > h[tets].min(axis=1)
    report = {"tetrahedra_to_refine": int(refine.sum()), "tetrahedra_in": int(len(tets))}
    if not refine.any():
        return mesh.copy(), report
    # metric: the target where it is smaller than the current size, else the current size
    metric = np.minimum(h, h_in)
    vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(len(tets), np.int32)
    mm = mmgpy.MmgMesh3D()
    mm.set_mesh_size(vertices=len(pts), tetrahedra=len(tets), triangles=mesh.n_faces)
    mm.set_vertices(np.ascontiguousarray(pts, np.float64))
    mm.set_tetrahedra(np.ascontiguousarray(tets, np.int32), np.ascontiguousarray(vt, np.int32))
    if mesh.n_faces:
        ft = mesh.face_tags if mesh.face_tags is not None else np.zeros(mesh.n_faces, np.int32)
        mm.set_triangles(np.ascontiguousarray(mesh.faces, np.int32), np.ascontiguousarray(ft, np.int32))
    mm.set_field("metric", np.ascontiguousarray(metric.reshape(-1, 1), np.float64))
    keep = np.flatnonzero(~refine)
    if len(keep):
        mm.set_required_tetrahedra(np.ascontiguousarray(keep, np.int32))
    opts = {"verbose": -1}
    if hausd is not None:
        opts["hausd"] = float(hausd)
    if hgrad is not None:
        opts["hgrad"] = float(hgrad)
    try:
        res = mm.remesh(**opts)
    except Exception as exc:
        raise MeshError(f"MMG3D failed ({' '.join(str(exc).split())[:160]})") from None
    if isinstance(res, dict) and res.get("return_code", 0) not in (0, None):
        raise MeshError(f"MMG3D failed (return code {res.get('return_code')})")
    V = np.asarray(mm.get_vertices(), np.float64)
    T, tr = mm.get_tetrahedra_with_refs()
    T = np.asarray(T, np.int64).reshape(-1, 4)
    F, fr = mm.get_triangles_with_refs()
    F = np.asarray(F, np.int64).reshape(-1, 3)
    # MMG rescales internally: snap the vertices it kept back to the exact input coordinates
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(pts).query(V)
    same = dist <= 1e-9 * max(mesh.diagonal(), 1e-300)
    V[same] = pts[idx[same]]
    neg = _signed6(V, T) < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    # point arrays: exact on kept vertices, barycentric in the input tet elsewhere
    point_data = {}
    if mesh.point_data:
        new = np.flatnonzero(~same)
        if len(new):
            cell, bary = _locate_in_tets(pts, tets, V[new])
        for k, arr in mesh.point_data.items():
            arr = np.asarray(arr)
            if arr.shape[0] != len(pts):
                continue
            out = np.zeros((len(V),) + arr.shape[1:], arr.dtype if arr.dtype.kind == "f" else np.float64)
            out[same] = arr[idx[same]]
            if len(new):
                vals = arr[tets[cell]]  # (q, 4, ...)
                out[new] = np.einsum("qk,qk...->q...", bary, vals.astype(np.float64))
            point_data[k] = out
    out_mesh = VolumeMesh(V, T, "tetra", np.asarray(tr, np.int32), F, np.asarray(fr, np.int32), point_data,
                          field_data=dict(mesh.field_data), tags_source=mesh.tags_source)
    report.update(tetrahedra_out=int(len(T)), kept_unchanged=int(len(keep)))
    return out_mesh, report


# ----------------------------------------------------------------- mesh-connection (paper §2.4.1)


def _connect_rings(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Band of n1 + n2 triangles between two ordered, co-rotating rings, indices into
    vstack([p1, p2]) (the surface connection of ``cardiomesh_cli.connection``)."""
    from .connection import connect_rings

    return np.asarray(connect_rings(p1, p2, reverse2=False), np.int64).reshape(-1, 3)


def _remesh_walls(s: Surface, size: float, wall_tags: list[int]) -> Surface:
    """Remesh only the wall triangles at edge length ``size``, every other triangle
    and point bit-identical (``cardiomesh_cli.remesh.remesh_surface``)."""
    from .remesh import remesh_surface

    return remesh_surface(s, float(size), tags=[int(t) for t in wall_tags])


def ring_pair_costs(r1: list, r2: list) -> np.ndarray:
    """Mean distance between rings (symmetric: mean of both one-sided means)."""
    from scipy.spatial import cKDTree

    cost = np.zeros((len(r1), len(r2)))
    for i, a in enumerate(r1):
        for j, b in enumerate(r2):
            d1 = cKDTree(b.points).query(a.points)[0].mean()
            d2 = cKDTree(a.points).query(b.points)[0].mean()
            cost[i, j] = 0.5 * (d1 + d2)
    return cost


def parse_pairs(text: str, r1: list, r2: list) -> list[tuple[int, int]]:
    """'1:2,2:1' or 'R1:R2,...' -> index pairs; each ring used once."""
    pairs = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if ":" not in part:
            raise InputError(f"--pair: {part!r} is not I:J")
        a, b = (x.strip().upper().lstrip("R") for x in part.split(":", 1))
        try:
            i, j = int(a) - 1, int(b) - 1
        except ValueError:
            raise InputError(f"--pair: {part!r} is not I:J (ring numbers or labels R1, R2, ...)") from None
        if not (0 <= i < len(r1) and 0 <= j < len(r2)):
            raise InputError(f"--pair: {part!r} names a ring that does not exist "
                             f"({len(r1)} rings on mesh 1, {len(r2)} on mesh 2)")
        pairs.append((i, j))
    if sorted(p[0] for p in pairs) != list(range(len(r1))) or sorted(p[1] for p in pairs) != list(range(len(r2))):
        raise InputError(f"--pair must use each of the {len(r1)} rings of each mesh exactly once")
    return pairs


def _boundary_surface_of(m: VolumeMesh, path, which: str) -> Surface:
    from . import topology

    if m.cell_type != "tetra":
        raise InputError(f"{which} is hexahedral; mesh-connection needs tetrahedra", path)
    if m.n_faces == 0 or m.face_tags is None:
        raise InputError(f"{which} has no tagged boundary triangles", path,
                         hint="mesh it with 'cardiomesh tetmesh', which writes them")
    info = topology.edge_info(m.faces)
    nb = int((info.counts == 1).sum())
    if nb:
        raise MeshError(f"the boundary surface of {which} is open ({nb} boundary edges)", path,
                        hint="mesh-connection needs closed input meshes")
    return Surface(m.points, m.faces, m.face_tags)


def connect_meshes(m1: VolumeMesh, m2: VolumeMesh, tags1: list[int], tags2: list[int], size: float,
                   pair: str = "auto", volume_tags: list[int] | None = None, wall_tags: list[int] | None = None,
                   threads: int = 1, paths=(None, None)) -> tuple[VolumeMesh, dict]:
    """Mesh-connection (paper §2.4.1): join two tetrahedral meshes by a conforming
    connecting mesh Ω3 between the regions ``tags1`` of Ω1 and ``tags2`` of Ω2.

    1. extract T1 ⊂ ∂Ω1 and T2 ⊂ ∂Ω2; 2. their rings (same count n, else exit 2);
    3. pair the rings (minimum mean distance, or ``pair``), connect each pair with
    the surface connection into a wall Σw^j with its own tag; Σ3 = T1 ∪ T2 ∪ walls;
    4. remesh only the walls at ``size``; 5. mesh Σ3 conformingly; 6. merge
    Ω1, Ω2, Ω3 removing the repeated points.  Returns (mesh, report)."""
    from scipy.optimize import linear_sum_assignment

    from . import topology
    from .rings import extract_rings
    from .validate import failures

    if not size > 0:
        raise InputError(f"--size must be positive (got {size})")
    s1 = _boundary_surface_of(m1, paths[0], "mesh 1")
    s2 = _boundary_surface_of(m2, paths[1], "mesh 2")
    for s, tags, path, k in ((s1, tags1, paths[0], 1), (s2, tags2, paths[1], 2)):
        if not tags:
            raise InputError(f"--tags{k}: give the tags of the region to connect", path)
        missing = sorted(set(tags) - set(np.unique(s.tags).tolist()))
        if missing:
            raise InputError(f"--tags{k}: tag {', '.join(map(str, missing))} not on the boundary", path,
                             hint="boundary tags: " + ", ".join(map(str, np.unique(s.tags).tolist())))
    T1 = s1.select_cells(np.isin(s1.tags, tags1))
    T2 = s2.select_cells(np.isin(s2.tags, tags2))
    r1, r2 = extract_rings(T1), extract_rings(T2)
    if len(r1) != len(r2):
        raise InputError(f"the regions to connect are not topologically equivalent: tags {','.join(map(str, tags1))} "
                         f"of mesh 1 have {len(r1)} boundary rings, tags {','.join(map(str, tags2))} of mesh 2 have {len(r2)}",
                         paths[0], hint="mesh-connection needs the same number of rings on both")
    if not r1:
        raise InputError("the selected regions have no boundary ring (they are closed surfaces)", paths[0])
    if pair in (None, "", "auto"):
        cost = ring_pair_costs(r1, r2)
        rows, cols = linear_sum_assignment(cost)
        pairs = [(int(i), int(j)) for i, j in zip(rows, cols)]
    else:
        pairs = parse_pairs(pair, r1, r2)
    n = len(pairs)
    # tags: walls after every surface tag, volumes: keep Ω1/Ω2's unless told
    all_face = set(np.unique(s1.tags).tolist()) | set(np.unique(s2.tags).tolist())
    if wall_tags is None or len(wall_tags) == 0:
        wall_tags = [max(all_face) + 1 + j for j in range(n)]
    if len(wall_tags) != n:
        raise InputError(f"--wall-tags needs {n} tags (one per ring pair), got {len(wall_tags)}")
    if set(wall_tags) & all_face or len(set(wall_tags)) != n:
        raise InputError(f"--wall-tags {','.join(map(str, wall_tags))} must be new, distinct tags",
                         hint="surface tags in use: " + ", ".join(map(str, sorted(all_face))))
    vt1 = m1.volume_tags if m1.volume_tags is not None else np.ones(m1.n_cells, np.int32)
    vt2 = m2.volume_tags if m2.volume_tags is not None else np.ones(m2.n_cells, np.int32)
    if volume_tags:
        if len(volume_tags) != 3 or len(set(volume_tags)) != 3:
            raise InputError("--volume-tags needs three distinct tags A,B,C (mesh 1, mesh 2, connection)")
        vt1 = np.full(m1.n_cells, volume_tags[0], np.int32)
        vt2 = np.full(m2.n_cells, volume_tags[1], np.int32)
        vt3 = volume_tags[2]
    else:
        if set(np.unique(vt1).tolist()) & set(np.unique(vt2).tolist()):
            vt2 = np.full(m2.n_cells, int(vt1.max()) + 1, np.int32)
        vt3 = int(max(vt1.max(), vt2.max())) + 1

    # Σ3 = flip(T1) ∪ flip(T2) ∪ walls (T1, T2 face into the gap: outward from Ω1, Ω2)
    off = T1.n_points
    pts = np.vstack([T1.points, T2.points])
    parts = [T1.triangles[:, ::-1], T2.triangles[:, ::-1] + off]
    ptags = [T1.tags, T2.tags]
    for j, (a, b) in enumerate(pairs):  # loop over ring pairs (few)
        ra, rb = r1[a], r2[b]
        ia = ra.vertices
        ib = rb.vertices + off
        if np.dot(ra.normal, rb.normal) < 0:  # co-rotating rings for the connection
            ib = ib[::-1]
        band = _connect_rings(pts[ia], pts[ib])
        ids = np.concatenate([ia, ib])
        band = ids[band]
        # orient the band against the flipped regions: a ring edge must be traversed
        # in opposite directions by the band and by the region
        region = np.vstack(parts[:2])
        he_r = set(map(tuple, topology.halfedges(region).tolist()))
        he_b = topology.halfedges(band).tolist()
        same = sum(1 for e in he_b if tuple(e) in he_r)
        if same > 0:
            band = band[:, ::-1]
        parts.append(band)
        ptags.append(np.full(len(band), wall_tags[j], np.int32))
    sigma3 = Surface(pts, np.vstack(parts), np.concatenate(ptags))
    probs = failures(sigma3, ("closed", "manifold", "oriented"))
    if probs:
        raise MeshError(f"the connecting surface Σ3 is not a closed oriented surface: {probs[0]}", paths[0],
                        hint="check the ring pairing (--pair)")
    # step 4: remesh the walls only
    sigma3 = _remesh_walls(sigma3, size, wall_tags)
    # the regions must be untouched (bit-identical) or the meshes would not conform
    keepmask = ~np.isin(sigma3.tags, wall_tags)
    used = np.unique(sigma3.triangles[keepmask])
    ref = np.unique(np.vstack([T1.points, T2.points]), axis=0)
    got = np.unique(sigma3.points[used], axis=0)
    if len(got) != len(ref) or not np.array_equal(got, ref):
        raise MeshError("remeshing the walls changed the connected regions", paths[0])
    probs = failures(sigma3, CONFORMING_REQUIREMENTS + ("oriented",))
    if probs:
        raise MeshError(f"the connecting surface Σ3 is not valid after remeshing the walls: {probs[0]}", paths[0],
                        hint="a smaller --size, or rings closer together")
    # step 5: Ω3, conforming to Σ3
    m3 = conforming_tetmesh(sigma3, size, None, vt3, threads=threads)
    # step 6: merge, removing the repeated points (bit-identical at T1, T2 and the rings)
    allp = np.vstack([m1.points, m2.points, m3.points])
    uniq, first, inv = np.unique(allp, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(first, kind="stable")  # keep the input point order: Ω1's points first
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    gid = rank[inv]
    P = allp[first[order]]
    o2, o3 = m1.n_points, m1.n_points + m2.n_points
    cells = np.vstack([gid[m1.cells], gid[m2.cells + o2], gid[m3.cells + o3]])
    vtags = np.concatenate([vt1, vt2, np.full(m3.n_cells, vt3, np.int32)]).astype(np.int32)
    wall = np.isin(m3.face_tags, wall_tags)
    faces = np.vstack([gid[m1.faces], gid[m2.faces + o2], gid[m3.faces[wall] + o3]])
    ftags = np.concatenate([m1.face_tags, m2.face_tags, m3.face_tags[wall]]).astype(np.int32)
    out = VolumeMesh(P, cells, "tetra", vtags, faces, ftags, tags_source=m1.tags_source)
    # the result must conform: T1, T2 interior (two tets each), boundary = the rest + walls
    bnd, over = topology.tet_boundary_faces(cells)
    if over.size:
        raise MeshError(f"the merged mesh is not conforming ({over.size} faces in more than two tetrahedra)", paths[0])
    expect = np.vstack([gid[m1.faces[~np.isin(m1.face_tags, tags1)]], gid[m2.faces[~np.isin(m2.face_tags, tags2)] + o2],
                        gid[m3.faces[wall] + o3]])
    a = np.sort(bnd, axis=1)
    b = np.sort(expect, axis=1)
    if len(a) != len(b) or not np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]):
        raise MeshError("the merged mesh is not conforming at the interfaces (hanging nodes)", paths[0])
    report = {"rings": n, "pairs": [(r1[i].label, r2[j].label) for i, j in pairs], "wall_tags": list(map(int, wall_tags)),
              "volume_tags": [sorted(set(vt1.tolist())), sorted(set(vt2.tolist())), int(vt3)],
              "connection_tets": int(m3.n_cells), "tets": int(out.n_cells)}
    return out, report
