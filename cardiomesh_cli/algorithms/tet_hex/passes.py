"""Tet-hex pass by pass (Fedele & Quarteroni, Section 2.4.3): tet → 4 hexes,
triangle → 3 quads, and refine-by-splitting passes (hex → 8, quad → 4) carrying the
unique edges and faces so that each pass costs a few gathers; the exact O(n)
conformity check against the carried topology."""

from __future__ import annotations

from functools import lru_cache
import numpy as np
from ...errors import InputError
from ...mesh import VolumeMesh
from ...kernels.cells import HEX_EDGES, HEX_FACES, HEX_PARAM, QUAD_EDGES, TET_CORNERS, TET_EDGES, TET_FACES, sort4, sorted_pairs, unique_rows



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
        raise InputError("tet-hex needs a tetrahedral mesh (the input has hexahedra; refine it by splitting instead)")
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
    te = np.sort(tets[:, TET_EDGES], axis=2).reshape(-1, 2)
    fe = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]], axis=2).reshape(-1, 2)
    n_e, e_inv, e_first = unique_rows(np.concatenate([te, fe]))
    e_nodes = np.concatenate([te, fe])[e_first]
    del te, fe
    tet_e = e_inv[:6 * T].reshape(T, 6) + n
    tri_e = e_inv[6 * T:].reshape(B, 3) + n
    # faces: 4 per tet + 1 per boundary triangle
    tf = np.sort(tets[:, TET_FACES], axis=2).reshape(-1, 3)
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
    for k, (a, b, c, d) in enumerate(TET_CORNERS):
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
    return next(e for e in range(12) if set(HEX_EDGES[e]) == {a, b})


#: local edge index of edge k (face vertex k -> k+1) of each local hex face
_HEX_FACE_EDGES = np.array([[_local_edge(f[k], f[(k + 1) % 4]) for k in range(4)] for f in HEX_FACES])
#: the two local faces that contain each local edge
_EDGE_FACES = np.array([[f for f in range(6) if set(HEX_EDGES[e]) <= set(HEX_FACES[f])] for e in range(12)])


def hex_topology(hexes: np.ndarray, quads: np.ndarray) -> HexTopology:
    """The unique edges and faces by sorting (once, on the coarsest hex mesh)."""
    hexes = np.asarray(hexes, np.int64)
    quads = np.asarray(quads, np.int64)
    H, Q = len(hexes), len(quads)
    alle = np.concatenate([sorted_pairs(hexes[:, HEX_EDGES[:, 0]], hexes[:, HEX_EDGES[:, 1]]).reshape(-1, 2),
                           sorted_pairs(quads[:, QUAD_EDGES[:, 0]], quads[:, QUAD_EDGES[:, 1]]).reshape(-1, 2)])
    _, e_inv, e_first = unique_rows(alle)
    edge_nodes = alle[e_first]
    del alle
    hex_e = e_inv[:12 * H].reshape(H, 12)
    quad_e = e_inv[12 * H:].reshape(Q, 4)
    allf = np.concatenate([hexes[:, HEX_FACES].reshape(-1, 4), quads])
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
        return _corner_of(np.array(p) // 2, HEX_PARAM)

    def edge_of(p):  # the parent edge whose midpoint is lattice point p
        ax = [i for i in range(3) if p[i] == 1][0]
        a = list(p); a[ax] = 0
        b = list(p); b[ax] = 2
        return _local_edge(corner(a), corner(b))

    def face_of(p):  # the parent face whose centre is lattice point p
        ax = [i for i in range(3) if p[i] != 1][0]
        corners = set(np.flatnonzero(HEX_PARAM[:, ax] == p[ax] // 2).tolist())
        return next(f for f in range(6) if set(HEX_FACES[f]) == corners)

    edges, faces = [], []
    for ci, cj, ck in HEX_PARAM:
        pts = [(ci + di, cj + dj, ck + dk) for di, dj, dk in HEX_PARAM]
        row = []
        for a, b in HEX_EDGES:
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
        for fv in HEX_FACES:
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
                    corners = set(np.flatnonzero(HEX_PARAM[:, ax] == lp[ax] // 2).tolist())
                    lf = next(f for f in range(6) if set(HEX_FACES[f]) == corners)
                    lat[:, col] = n + E + hfT[lf]
                elif mid == 1:
                    ax = next(a for a in range(3) if lp[a] == 1)
                    a_ = list(lp); a_[ax] = 0
                    b_ = list(lp); b_[ax] = 2
                    le = _local_edge(_corner_of(np.array(a_) // 2, HEX_PARAM), _corner_of(np.array(b_) // 2, HEX_PARAM))
                    lat[:, col] = n + heT[le]
                else:
                    lat[:, col] = hT[_corner_of(np.array(lp) // 2, HEX_PARAM)]
    pos = {kk: i for i, kk in enumerate(keys)}
    sel = np.array([[pos[(ci + di, cj + dj, ck + dk)] for (di, dj, dk) in HEX_PARAM]
                    for (ci, cj, ck) in HEX_PARAM]).ravel()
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
        for k, (i, j) in enumerate(HEX_EDGES):
            e = he[k]
            lo, hi = np.minimum(h[i], h[j]), np.maximum(h[i], h[j])
            bad_e = bad_e or not (np.array_equal(en0[e], lo) and np.array_equal(en1[e], hi))
        hf = np.ascontiguousarray(topo.hex_f[a:a + chunk].T)
        for k, face in enumerate(HEX_FACES):
            f = hf[k]
            got = sort4(h[face[0]], h[face[1]], h[face[2]], h[face[3]])
            want = sort4(*(x[f] for x in fn))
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
        got, want = sort4(*(q[:, k] for k in range(4))), sort4(*(x[f] for x in fn))
        if not all(np.array_equal(g, w) for g, w in zip(got, want)):
            out.append("boundary quads do not match their faces")
        elif (use[topo.quad_f] != 1).any():
            out.append(f"{int((use[topo.quad_f] != 1).sum())} boundary quads are not the face of exactly one hexahedron")
    return out
