"""Tet-hex with N refine-by-splitting passes in one pass over the tetrahedra.

Splitting a tetrahedron into 4 hexahedra (edge midpoints, face centroids,
barycentre) and then splitting every hexahedron into 8 (edge midpoints, face and
cell centres) N times only ever takes averages, so every point of the result is
a fixed barycentric combination of the 4 vertices of the tetrahedron it lies
in, and the children of one tetrahedron are the image of one *template* — the
same subdivision of a reference tetrahedron — under the tetrahedron's affine
map.  This module builds that template once (with the ordinary pass-by-pass
splitter of :mod:`cardiomesh_cli.volume` on a single reference tetrahedron) and
then produces the whole mesh with a handful of gathers:

* every point of the result belongs to exactly one entity of the input mesh —
  a vertex, the interior of an edge, of a face or of a tetrahedron — and is
  numbered by (entity, position within the entity).  Positions on an edge and on
  a face are taken in a canonical frame (the entity's vertices in increasing id),
  so the two tetrahedra sharing a face, and all tetrahedra around an edge, name
  each shared point with the same id: the result is conforming by construction
  and no sort over the (millions of) new edges and faces is needed;
* the coordinates of each point are computed once, from its entity's vertices;
* the connectivity is one gather ``local_ids[:, template]``.

The checks are exact consequences of the construction, verified rather than
assumed: the template itself is checked once (conforming, every quad a
hexahedron face, positive corner Jacobians in the reference tetrahedron, the
subdivision of a face the same from all of its sides), and on the output every
tetrahedron's local points are checked to sit where its affine map puts them —
which catches any wrong id — and every tetrahedron to be positively oriented
(the corner Jacobians of its children are those of the template times the
determinant of its affine map).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ...errors import InputError
from ...mesh import VolumeMesh
from ...kernels.topology import tet_volumes
from ...kernels.cells import TET_EDGES, TET_FACES, decode_keys, keys_fit, tri_keys, hex_faces, unique_rows
from ...kernels.topology import unique_sorted

_TRI_EDGES = np.array([[0, 1], [0, 2], [1, 2]])  # = tet edges 0, 1, 3 of face (0, 1, 2)
_PERMS = list(itertools.permutations(range(3)))


def _order_code(a, b, c):
    """A code 0..7 of the order of three distinct ids (6 codes occur)."""
    return (a < b).astype(np.int8) * 4 + (a < c).astype(np.int8) * 2 + (b < c).astype(np.int8)


def _code_of_perm(p) -> int:
    """Code of ids whose increasing order is (p[0], p[1], p[2]) (rank of position k)."""
    rank = np.empty(3, int)
    rank[list(p)] = [0, 1, 2]
    a, b, c = rank
    return int((a < b) * 4 + (a < c) * 2 + (b < c))


@dataclass(frozen=True)
class Template:
    """The subdivision of the reference tetrahedron (and of its face 0, 1, 2)."""

    n: int                 # RBS passes
    denom: int             # barycentric weights are integers / denom
    weights: np.ndarray    # (P, 4) integer barycentric weights of the template points
    hexes: np.ndarray      # (4·8^n, 8) template point ids
    quads: np.ndarray      # (3·4^n, 4) template point ids (on face 0, 1, 2, its orientation)
    edge_params: np.ndarray  # (ne,) canonical positions on an edge: weight of the larger-id vertex
    face_triples: np.ndarray  # (nf, 3) canonical positions in a face: weights of its sorted vertices
    n_cell: int            # points inside a tetrahedron
    # per template point: kind (0 vertex, 1 edge, 2 face, 3 cell) and its local entity
    kind: np.ndarray
    entity: np.ndarray
    edge_fwd: np.ndarray   # position on the edge when its local lower vertex has the lower id
    edge_rev: np.ndarray   # ... when it has the higher id
    face_pos: np.ndarray   # (P, 8): position in the face for each order code
    cell_pos: np.ndarray   # position inside the tetrahedron
    min_ref_sj: float      # smallest corner scaled Jacobian of the template hexes (reference tet)

    @property
    def n_edge(self) -> int:
        return len(self.edge_params)

    @property
    def n_face(self) -> int:
        return len(self.face_triples)


def _key_index(rows: np.ndarray) -> dict:
    return {tuple(int(x) for x in r): i for i, r in enumerate(rows)}


@lru_cache(maxsize=8)
def template(n: int) -> Template:
    """Build and check the template for ``n`` RBS passes (cached)."""
    from ...validate import hex_mesh_problems
    from .passes import refine_by_splitting, tet_to_hex

    ref = VolumeMesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]), np.array([[0, 1, 2, 3]]),
                     "tetra", np.array([1]), np.array([[0, 1, 2]]), np.array([1]))
    m = tet_to_hex(ref)
    for _ in range(n):
        m = refine_by_splitting(m)
    x = m.points
    denom = 12 * 8 ** n
    wf = np.column_stack([1.0 - x.sum(axis=1), x]) * denom
    w = np.rint(wf).astype(np.int64)
    if np.abs(wf - w).max() > 1e-3 or (w.sum(axis=1) != denom).any() or (w < 0).any():
        raise AssertionError("tet-hex template: weights are not exact")
    nz = w > 0
    count = nz.sum(axis=1)
    P = len(w)
    kind = count - 1
    entity = np.zeros(P, np.int64)
    # vertices: the nonzero weight; edges: local edge index; faces: local face index
    entity[kind == 0] = np.argmax(nz[kind == 0], axis=1)
    for k, (i, j) in enumerate(TET_EDGES):
        entity[(kind == 1) & nz[:, i] & nz[:, j]] = k
    for k, f in enumerate(TET_FACES):
        entity[(kind == 2) & nz[:, f].all(axis=1)] = k

    # canonical edge positions (weight of the second vertex along edge 0-1), symmetric
    on_e0 = (kind == 1) & (entity == 0)
    edge_params = np.sort(w[on_e0, 1])
    if not np.array_equal(edge_params, np.sort(denom - edge_params)):
        raise AssertionError("tet-hex template: edge subdivision is not symmetric")
    epos = {int(v): i for i, v in enumerate(edge_params)}
    edge_fwd = np.full(P, -1, np.int64)
    edge_rev = np.full(P, -1, np.int64)
    for k, (i, j) in enumerate(TET_EDGES):
        sel = np.flatnonzero((kind == 1) & (entity == k))
        if len(sel) != len(edge_params):
            raise AssertionError("tet-hex template: edges differ")
        edge_fwd[sel] = [epos[int(v)] for v in w[sel, j]]   # lower local vertex has the lower id
        edge_rev[sel] = [epos[int(v)] for v in w[sel, i]]

    # canonical face positions: the triples on face 0 (weights of vertices 0, 1, 2), sorted
    on_f0 = (kind == 2) & (entity == 0)
    face_triples = np.array(sorted(map(tuple, w[on_f0][:, :3].tolist())), np.int64).reshape(-1, 3)
    fpos = _key_index(face_triples)
    face_pos = np.full((P, 8), -1, np.int64)
    for k, f in enumerate(TET_FACES):
        sel = np.flatnonzero((kind == 2) & (entity == k))
        if len(sel) != len(face_triples):
            raise AssertionError("tet-hex template: faces differ")
        local = w[sel][:, f]
        for p in _PERMS:  # ids increasing in local order p: the canonical triple is local[:, p]
            face_pos[sel, _code_of_perm(p)] = [fpos[tuple(int(v) for v in r)] for r in local[:, list(p)]]
    n_cell = int((kind == 3).sum())

    # the template's own checks
    probs = hex_mesh_problems(m)
    if probs:
        raise AssertionError(f"tet-hex template: {probs[0]}")
    # the fine faces on each tet face, as sets of canonical barycentric triples, must be
    # the same from every side and under every vertex order (so neighbours match)
    quad_sets = []
    all_faces = hex_faces(m.cells)
    for f in TET_FACES:
        other = next(v for v in range(4) if v not in f)
        on = w[:, other] == 0
        hf = all_faces[on[all_faces].all(axis=1)]
        for p in _PERMS:
            tri = w[hf][:, :, f][:, :, list(p)]
            quad_sets.append(frozenset(frozenset(map(tuple, q.tolist())) for q in tri))
    if len(set(quad_sets)) != 1 or len(quad_sets[0]) != len(m.faces):
        raise AssertionError("tet-hex template: face subdivisions do not match between neighbours")
    qset = frozenset(frozenset(map(tuple, w[q][:, :3].tolist())) for q in m.faces)
    if qset != quad_sets[0]:
        raise AssertionError("tet-hex template: boundary quads are not hexahedron faces")
    from ...kernels.quality import hex_scaled_jacobian

    min_sj = float(hex_scaled_jacobian(m.points, m.cells).min())
    if min_sj <= 0:
        raise AssertionError("tet-hex template: a corner Jacobian is not positive")
    # points ordered by (kind, entity): each entity's points are one slice of a row
    order = np.lexsort((np.arange(P), entity, kind))
    new_of = np.empty(P, np.int64)
    new_of[order] = np.arange(P)
    cell_pos = np.full(P, -1, np.int64)
    cell_pos[np.flatnonzero(kind[order] == 3)] = np.arange(n_cell)
    return Template(n, denom, w[order], new_of[np.asarray(m.cells, np.int64)], new_of[np.asarray(m.faces, np.int64)],
                    edge_params, face_triples, n_cell, kind[order], entity[order], edge_fwd[order],
                    edge_rev[order], face_pos[order], cell_pos, min_sj)


# ----------------------------------------------------------------- the mesh


def _edge_keys(a, b, n):
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return lo.astype(np.int64) * n + hi


def _face_keys(a, b, c, n):
    """One int64 key per triangle (volume's packed keys), or None when ids need > 21 bits."""
    return tri_keys(a, b, c) if keys_fit(n) else None


def _lookup(sorted_keys, keys, what: str):
    i = np.searchsorted(sorted_keys, keys)
    i[i == len(sorted_keys)] = 0
    bad = sorted_keys[i] != keys
    if bad.any():
        raise InputError(f"{int(bad.sum())} boundary triangles are not faces of a tetrahedron ({what})")
    return i


class _Numbering:
    """Global ids of the points of the result: vertices, then edge, face and cell interiors."""

    def __init__(self, tets: np.ndarray, n: int, tpl: Template):
        T = len(tets)
        self.n = n
        ek = np.concatenate([_edge_keys(tets[:, i], tets[:, j], n) for i, j in TET_EDGES])
        self.edge_keys, inv = np.unique(ek, return_inverse=True)
        self.tet_edges = inv.reshape(6, T).T
        fk = [_face_keys(tets[:, i], tets[:, j], tets[:, k], n) for i, j, k in TET_FACES]
        if fk[0] is None:  # ids too large to pack three into one int64
            rows = np.sort(tets[:, TET_FACES].transpose(1, 0, 2).reshape(-1, 3), axis=1)
            _, finv, first = unique_rows(rows)
            self.face_keys = None
            self.face_rows = rows[first]
            self.tet_faces = finv.reshape(4, T).T
        else:
            self.face_keys, finv = np.unique(np.concatenate(fk), return_inverse=True)
            self.tet_faces = finv.reshape(4, T).T
            self.face_rows = None
        self.E = len(self.edge_keys)
        self.F = len(self.face_keys) if self.face_keys is not None else len(self.face_rows)
        self.off_e = n
        self.off_f = n + self.E * tpl.n_edge
        self.off_c = self.off_f + self.F * tpl.n_face
        self.total = self.off_c + T * tpl.n_cell

    def edge_nodes(self) -> np.ndarray:
        return np.stack([self.edge_keys // self.n, self.edge_keys % self.n], axis=1)

    def face_nodes(self) -> np.ndarray:
        if self.face_rows is not None:
            return self.face_rows
        return decode_keys(self.face_keys)


def _local_ids(verts: np.ndarray, edge_ids: np.ndarray, face_ids: np.ndarray, cell_ids, tpl: Template,
               num: _Numbering, points: np.ndarray, local_edges, local_faces) -> np.ndarray:
    """(K, len(points)) global ids of the template points ``points`` for K elements
    (tetrahedra or boundary triangles) given their vertices, edge ids (local edge
    order ``local_edges``) and face ids (local faces ``local_faces``)."""
    K = len(verts)
    idt = np.int64
    out = np.empty((K, len(points)), idt)
    kind, ent = tpl.kind[points], tpl.entity[points]

    def block(mask):  # the template orders points by (kind, entity): one slice each
        cols = np.flatnonzero(mask)
        if len(cols) and cols[-1] - cols[0] + 1 == len(cols):
            return slice(int(cols[0]), int(cols[-1]) + 1), cols
        return cols, cols

    for v in range(verts.shape[1]):
        sl, cols = block((kind == 0) & (ent == v))
        out[:, sl] = verts[:, v:v + 1]
    for le, (i, j) in enumerate(local_edges):
        k = next(e for e, (a, b) in enumerate(TET_EDGES) if (a, b) == (i, j))
        sl, cols = block((kind == 1) & (ent == k))
        if not len(cols):
            continue
        fwd = (verts[:, i] < verts[:, j])[:, None]
        base = (num.off_e + edge_ids[:, le].astype(idt) * tpl.n_edge)[:, None]
        out[:, sl] = np.where(fwd, tpl.edge_fwd[points[cols]][None, :], tpl.edge_rev[points[cols]][None, :])
        out[:, sl] += base
    for lf, f in enumerate(local_faces):
        k = next(e for e, g in enumerate(TET_FACES) if tuple(g) == tuple(f))
        sl, cols = block((kind == 2) & (ent == k))
        if not len(cols):
            continue
        code = _order_code(verts[:, f[0]], verts[:, f[1]], verts[:, f[2]])
        table = np.ascontiguousarray(tpl.face_pos[points[cols]].T)  # (8, ncols)
        out[:, sl] = table[code]
        out[:, sl] += (num.off_f + face_ids[:, lf].astype(idt) * tpl.n_face)[:, None]
    sl, cols = block(kind == 3)
    if len(cols):
        out[:, sl] = tpl.cell_pos[points[cols]][None, :]
        out[:, sl] += (num.off_c + cell_ids.astype(idt) * tpl.n_cell)[:, None]
    return out


def _combine_into(out: np.ndarray, values: np.ndarray, nodes: np.ndarray, weights: np.ndarray, denom: int) -> None:
    """``out`` (len(nodes), len(weights), k) = weighted sums of ``values`` (n, k) at each entity's nodes."""
    wt = weights.astype(np.float64) / denom  # (m, kk)
    chunk = max(1, (1 << 22) // max(1, weights.size * values.shape[1]))
    for lo in range(0, len(nodes), chunk):  # bounded temporaries
        np.matmul(wt[None], values[nodes[lo:lo + chunk]], out=out[lo:lo + chunk])


def _new_values(values, num: _Numbering, tets, tpl: Template, en, fn):
    """``values`` (points first) at every point of the result, in global order:
    float arrays interpolated linearly, integer arrays (labels) not averaged — each
    point takes the value of its entity's vertex with the largest weight."""
    values = np.asarray(values)
    ew = np.stack([tpl.denom - tpl.edge_params, tpl.edge_params], axis=1)
    cw = tpl.weights[tpl.kind == 3][np.argsort(tpl.cell_pos[tpl.kind == 3])]
    average = values.dtype.kind in "fc"
    flat = values.reshape(len(values), -1)
    out = np.empty((num.total, flat.shape[1]), values.dtype if not average else np.result_type(values.dtype, np.float64))
    out[:num.n] = flat
    at = num.n
    for nodes, wts in ((en, ew), (fn, tpl.face_triples), (tets, cw)):
        size = len(nodes) * len(wts)
        if size == 0:
            continue
        view = out[at:at + size].reshape(len(nodes), len(wts), flat.shape[1])
        if average:
            _combine_into(view, flat, nodes, wts, tpl.denom)
        else:
            view[:] = flat[nodes[:, np.argmax(wts, axis=1)]]
        at += size
    return out.reshape((num.total,) + values.shape[1:]).astype(values.dtype, copy=False)


def split(mesh: VolumeMesh, n: int, check: bool = True) -> VolumeMesh:
    """Tet-hex with ``n`` RBS passes of a tetrahedral mesh (see the module docstring).

    With ``check`` the result is verified against the template (every local point
    where the tetrahedron's affine map puts it; every tetrahedron positive)."""
    if mesh.cell_type != "tetra":
        raise InputError("tet-hex needs a tetrahedral mesh")
    tpl = template(n)
    pts = mesh.points
    npts = len(pts)
    tets = np.array(mesh.cells, np.int64)
    vol6 = 6.0 * tet_volumes(pts, tets)
    neg = vol6 < 0
    if neg.any():  # orient positively (swap two vertices): the template assumes it
        tets[neg] = tets[neg][:, [0, 2, 1, 3]]
        vol6 = np.abs(vol6)
    T = len(tets)
    num = _Numbering(tets, npts, tpl)
    en, fn = num.edge_nodes(), num.face_nodes()

    allp = np.arange(len(tpl.weights))
    L = _local_ids(tets, num.tet_edges, num.tet_faces, np.arange(T), tpl, num, allp, TET_EDGES, TET_FACES)
    hexes = np.take(L, tpl.hexes.ravel(), axis=1).reshape(-1, 8)  # contiguous (L[:, idx] is not: 10× slower)

    faces = np.asarray(mesh.faces, np.int64)
    quads = np.zeros((0, 4), np.int64)
    if len(faces):
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        eids = np.stack([_lookup(num.edge_keys, _edge_keys(faces[:, i], faces[:, j], npts), "edge")
                         for i, j in _TRI_EDGES], axis=1)
        fkey = _face_keys(a, b, c, npts)
        if fkey is not None:
            fids = _lookup(num.face_keys, fkey, "face")[:, None]
        else:
            rows = np.sort(faces, axis=1)
            _, ginv, _ = unique_rows(np.concatenate([num.face_rows, rows]))
            face_of_group = np.full(int(ginv.max()) + 1, -1, np.int64)
            face_of_group[ginv[:len(num.face_rows)]] = np.arange(len(num.face_rows))
            fids = face_of_group[ginv[len(num.face_rows):]]
            if (fids < 0).any():
                raise InputError(f"{int((fids < 0).sum())} boundary triangles are not faces of a tetrahedron")
            fids = fids[:, None]
        qpts = unique_sorted(tpl.quads)
        remap = np.full(len(tpl.weights), -1, np.int64)
        remap[qpts] = np.arange(len(qpts))
        Lq = _local_ids(faces, eids, fids, None, tpl, num, qpts, _TRI_EDGES, TET_FACES[:1])
        quads = np.take(Lq, remap[tpl.quads].ravel(), axis=1).reshape(-1, 4)

    # coordinates, each point once, from its own entity
    new_pts = _new_values(pts, num, tets, tpl, en, fn)
    if check:
        _check(new_pts, tets, L, tpl, vol6, mesh)
        if len(faces):
            _check_points(new_pts, faces, Lq, tpl.weights[qpts][:, :3], tpl.denom, mesh, "boundary quad")

    point_data = {}
    for name, arr in mesh.point_data.items():
        arr = np.asarray(arr)
        if arr.shape[0] == npts:
            point_data[name] = _new_values(arr, num, tets, tpl, en, fn)
    nh, nq = len(tpl.hexes), len(tpl.quads)
    vt = None if mesh.volume_tags is None else np.repeat(mesh.volume_tags, nh)
    ft = None if mesh.face_tags is None else np.repeat(mesh.face_tags, nq)
    cell_data = {k: np.repeat(v, nh, axis=0) for k, v in mesh.cell_data.items() if len(v) == T}
    face_data = {k: np.repeat(v, nq, axis=0) for k, v in mesh.face_data.items() if len(v) == len(faces)}
    return VolumeMesh(new_pts, hexes, "hexahedron", vt, quads, ft, point_data, cell_data, face_data,
                      dict(mesh.field_data), mesh.tags_source)


def _check_points(new_pts, verts, L, weights, denom, mesh, what: str, cols=None) -> None:
    """Every local point (template columns ``cols``, default all) of every element at its
    affine position: a wrong id anywhere puts some point in the wrong place."""
    from ...errors import MeshError

    if cols is None:
        cols = np.arange(L.shape[1])
    wt = weights[cols].astype(np.float64) / denom  # (P, k)
    chunk = max(64, (1 << 16) // max(1, len(cols)))  # ~64k points per chunk: in cache
    tol = 1e-9 * max(mesh.diagonal(), 1e-300)
    worst = 0.0
    for lo in range(0, len(verts), chunk):
        want = np.matmul(wt[None], mesh.points[verts[lo:lo + chunk]])  # (m, P, 3)
        got = new_pts[np.take(L[lo:lo + chunk], cols, axis=1)]
        worst = max(worst, float(np.abs(got - want).max()))
    if worst > tol:
        raise MeshError(f"tet-hex: a {what} point is {worst:.3g} from where it belongs (internal error)")


def _check(new_pts, tets, L, tpl: Template, vol6, mesh) -> None:
    from ...errors import MeshError

    scale = max(mesh.diagonal(), 1e-300) ** 3
    if (vol6 <= 1e-15 * scale).any():
        raise MeshError(f"tet-hex: {int((vol6 <= 1e-15 * scale).sum())} zero-volume tetrahedra")
    # points on vertices, edges and faces: their ids depend on the mesh (shared entities,
    # orientations) — checked for every tetrahedron; ids inside a tetrahedron depend only
    # on its index (offset + t·n_cell + position) — checked on the first tetrahedra
    shared = np.flatnonzero(tpl.kind < 3)
    _check_points(new_pts, tets, L, tpl.weights, tpl.denom, mesh, "hexahedron", shared)
    k = min(len(tets), 512)
    _check_points(new_pts, tets[:k], L[:k], tpl.weights, tpl.denom, mesh, "hexahedron")
    last = slice(max(0, len(tets) - k), len(tets))
    _check_points(new_pts, tets[last], L[last], tpl.weights, tpl.denom, mesh, "hexahedron")


__all__ = ["Template", "template", "split"]
