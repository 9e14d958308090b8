"""Mesh refinement (Fedele & Quarteroni, Section 2.4.2): local refinement of a
tetrahedral mesh by MMG3D to the size h = max{m, α f^β} of a point array, only
where that asks for smaller elements than the mesh has."""

from __future__ import annotations

import numpy as np
from ..errors import InputError, MeshError
from ..mesh import VolumeMesh
from ..kernels.cells import unique_rows
from ..kernels.cells import signed6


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


def check_parameters(alpha: float, beta: float, minimum: float) -> None:
    """The parameters' domain (InputError naming the parameter)."""
    for name, v in (("alpha", alpha), ("beta", beta), ("minimum", minimum)):
        if not v > 0:
            raise InputError(f"{name} must be positive (got {v})", param=name)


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
    check_parameters(alpha, beta, minimum)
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
    neg = signed6(V, T) < 0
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
