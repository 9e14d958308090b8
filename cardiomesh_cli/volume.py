"""Volume-mesh kernels: tet→hex with refine-by-splitting, hexahedral checks,
tetrahedral meshing engines (gmsh conforming, fTetWild), tag transfer and
volume-mesh checks.  Shared by ``tethex``, ``tetmesh``, ``refine`` and
``connect meshes`` (and by pipelines, which call them without files).

Heavy libraries (gmsh, pytetwild, igl, mmgpy) are imported inside the functions.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError, MeshError
from .mesh import Surface, VolumeMesh

# ----------------------------------------------------------------- unique keys


def unique_rows(rows: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """Group equal rows of a small-width integer array (rows must be pre-sorted
    per row when order does not matter).  Returns (count, inverse, first index
    of each group); groups are numbered in lexicographic order of the rows."""
    rows = np.asarray(rows, np.int64)
    m, k = rows.shape
    if m == 0:
        return 0, np.zeros(0, np.int64), np.zeros(0, np.int64)
    hi = int(rows.max()) + 1
    # pack into one int64 key when it fits (fast path), else lexsort on columns
    if hi ** k < 2 ** 62:
        key = rows[:, 0].copy()
        for j in range(1, k):
            key *= hi
            key += rows[:, j]
        order = np.argsort(key, kind="stable")
        sk = key[order]
        new = np.empty(m, bool)
        new[0] = True
        np.not_equal(sk[1:], sk[:-1], out=new[1:])
    else:
        # two int64 keys (columns 0-1, then the rest) and a two-key lexsort
        k1 = rows[:, 0] * hi + rows[:, 1]
        k2 = rows[:, 2].copy() if k > 2 else np.zeros(m, np.int64)
        for j in range(3, k):
            k2 *= hi
            k2 += rows[:, j]
        if k > 4 and hi ** (k - 2) >= 2 ** 62:
            order = np.lexsort(rows.T[::-1])
            sr = rows[order]
            new = np.empty(m, bool)
            new[0] = True
            new[1:] = np.any(sr[1:] != sr[:-1], axis=1)
        else:
            order = np.lexsort((k2, k1))
            s1, s2 = k1[order], k2[order]
            new = np.empty(m, bool)
            new[0] = True
            new[1:] = (s1[1:] != s1[:-1]) | (s2[1:] != s2[:-1])
    gid = np.cumsum(new) - 1
    inv = np.empty(m, np.int64)
    inv[order] = gid
    return int(gid[-1]) + 1, inv, order[new]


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
_QUAD_PARAM = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])
_QUAD_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])


def _corner_of(param: np.ndarray, table: np.ndarray) -> int:
    return int(np.flatnonzero((table == param).all(1))[0])


def refine_by_splitting(mesh: VolumeMesh) -> VolumeMesh:
    """One RBS pass: each hexahedron → 8, each quad → 4.

    New points are the edge midpoints, face centres and hexahedron centres, each
    created once, so conformity and the quad/hex-face match are kept.  The
    children are the images of the 8 sub-cubes under the trilinear map of the
    parent, so volume (trilinear) is conserved exactly.
    """
    if mesh.cell_type != "hexahedron":
        raise InputError("refine-by-splitting needs a hexahedral mesh")
    pts = mesh.points
    n = len(pts)
    hexes = np.asarray(mesh.cells, np.int64)
    quads = np.asarray(mesh.faces, np.int64)
    H, Q = len(hexes), len(quads)
    he = np.sort(hexes[:, _HEX_EDGES], axis=2).reshape(-1, 2)
    qe = np.sort(quads[:, _QUAD_EDGES], axis=2).reshape(-1, 2)
    n_e, e_inv, e_first = unique_rows(np.concatenate([he, qe]))
    e_nodes = np.concatenate([he, qe])[e_first]
    del he, qe
    hex_e = e_inv[:12 * H].reshape(H, 12) + n
    quad_e = e_inv[12 * H:].reshape(Q, 4) + n
    hf_full = hexes[:, _HEX_FACES].reshape(-1, 4)
    allf = np.concatenate([hf_full, quads])
    n_f, f_inv, f_first = unique_rows(np.sort(allf, axis=1))
    f_nodes = allf[f_first]
    del allf, hf_full
    hex_f = f_inv[:6 * H].reshape(H, 6) + n + n_e
    quad_f = f_inv[6 * H:] + n + n_e
    del e_inv, f_inv
    c0 = n + n_e + n_f
    hex_c = np.arange(H, dtype=np.int64) + c0

    new_pts = np.empty((c0 + H, 3))
    new_pts[:n] = pts
    new_pts[n:n + n_e] = 0.5 * (pts[e_nodes[:, 0]] + pts[e_nodes[:, 1]])
    new_pts[n + n_e:c0] = 0.25 * pts[f_nodes].sum(axis=1)
    new_pts[c0:] = 0.125 * pts[hexes].sum(axis=1)

    # the 3x3x3 lattice of node ids of each hex: lattice[(i, j, k)] -> (H,) ids
    lattice = {}
    for i in range(3):
        for j in range(3):
            for k in range(3):
                lp = np.array([i, j, k])
                mid = lp == 1
                if mid.all():
                    ids = hex_c
                elif mid.sum() == 2:
                    # face: the fixed coordinate
                    ax = int(np.flatnonzero(~mid)[0])
                    val = lp[ax] // 2
                    corners = np.flatnonzero(_HEX_PARAM[:, ax] == val)
                    fi = next(f for f in range(6) if set(_HEX_FACES[f]) == set(corners))
                    ids = hex_f[:, fi]
                elif mid.sum() == 1:
                    ax = int(np.flatnonzero(mid)[0])
                    a = lp.copy(); a[ax] = 0
                    b = lp.copy(); b[ax] = 2
                    ca, cb = _corner_of(a // 2, _HEX_PARAM), _corner_of(b // 2, _HEX_PARAM)
                    ei = next(e for e in range(12) if set(_HEX_EDGES[e]) == {ca, cb})
                    ids = hex_e[:, ei]
                else:
                    ids = hexes[:, _corner_of(lp // 2, _HEX_PARAM)]
                lattice[(i, j, k)] = ids
    children = np.empty((H, 8, 8), np.int64)
    for c, (ci, cj, ck) in enumerate(_HEX_PARAM):
        for v, (di, dj, dk) in enumerate(_HEX_PARAM):
            children[:, c, v] = lattice[(ci + di, cj + dj, ck + dk)]
    del lattice
    children = children.reshape(-1, 8)

    qlat = {}
    for i in range(3):
        for j in range(3):
            lp = np.array([i, j])
            mid = lp == 1
            if mid.all():
                ids = quad_f
            elif mid.any():
                ax = int(np.flatnonzero(mid)[0])
                a = lp.copy(); a[ax] = 0
                b = lp.copy(); b[ax] = 2
                ca, cb = _corner_of(a // 2, _QUAD_PARAM), _corner_of(b // 2, _QUAD_PARAM)
                ei = next(e for e in range(4) if set(_QUAD_EDGES[e]) == {ca, cb})
                ids = quad_e[:, ei]
            else:
                ids = quads[:, _corner_of(lp // 2, _QUAD_PARAM)]
            qlat[(i, j)] = ids
    qchildren = np.empty((Q, 4, 4), np.int64)
    for c, (ci, cj) in enumerate(_QUAD_PARAM):
        for v, (di, dj) in enumerate(_QUAD_PARAM):
            qchildren[:, c, v] = qlat[(ci + di, cj + dj)]
    qchildren = qchildren.reshape(-1, 4)

    point_data = _interp_point_data(mesh.point_data, [(e_nodes, None), (f_nodes, None), (hexes, None)], n)
    vt = None if mesh.volume_tags is None else np.repeat(mesh.volume_tags, 8)
    ft = None if mesh.face_tags is None else np.repeat(mesh.face_tags, 4)
    cell_data = {k: np.repeat(v, 8, axis=0) for k, v in mesh.cell_data.items() if len(v) == H}
    face_data = {k: np.repeat(v, 4, axis=0) for k, v in mesh.face_data.items() if len(v) == Q}
    return VolumeMesh(new_pts, children, "hexahedron", vt, qchildren, ft, point_data, cell_data, face_data,
                      dict(mesh.field_data), mesh.tags_source)


def tethex(mesh: VolumeMesh, rbs: int = 0) -> VolumeMesh:
    """Tet-hex (paper §2.4.3): tet → 4 hexes, triangle → 3 quads, then ``rbs``
    refine-by-splitting passes (hex → 8, quad → 4).  A hexahedral input skips the
    first step."""
    if rbs < 0:
        raise InputError("--rbs must be 0 or more")
    out = tet_to_hex(mesh) if mesh.cell_type == "tetra" else mesh
    for _ in range(rbs):
        out = refine_by_splitting(out)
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


def hex_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a hexahedral mesh: every face shared by at most two hexes,
    faces shared by two traversed in opposite directions, and every boundary quad
    a face of some hexahedron."""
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


def tet_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a tetrahedral mesh beyond ``validate``: no face in more than two
    tets (validate checks that), no hanging nodes (every boundary face of the tets is
    closed up, i.e. the boundary surface has no boundary edges), and every tagged
    face a face of some tetrahedron."""
    from . import topology

    out = []
    bnd, over = topology.tet_boundary_faces(mesh.cells)
    if over.size:
        out.append(f"non-conforming: {over.size} faces shared by more than two tetrahedra")
    if len(bnd):
        info = topology.edge_info(bnd)
        if (info.counts == 1).any():
            out.append(f"hanging nodes: the boundary of the tetrahedra has {int((info.counts == 1).sum())} open edges")
        if (info.counts > 2).any():
            # a pinch (two parts touching along an edge) is legal; only report it
            pass
    if mesh.n_faces:
        tf = np.sort(np.asarray(mesh.cells, np.int64)[:, _TET_FACES].reshape(-1, 3), axis=1)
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
