"""Point fields on surfaces: curvature, thickness, thickening, mesh size, smoothing.

The algorithms of Fedele & Quarteroni as plain functions on numpy arrays, so that
plugins and pipelines share one implementation:

* :func:`curvature` — mean / Gaussian / principal curvatures (libigl), signed
  with respect to the triangles' orientation (a sphere with outward normals has
  positive curvatures).
* :func:`surface_thickness` — Section 2.3.2, eq. (10) for one cavity and eq. (11)
  with the septum (two internal walls), then defined on the untagged rest by
  projection from the tagged region's boundary or by harmonic extension.
* :func:`thickening_displacement` / :func:`thicken_points` — Section 2.1.4,
  eqs. (2)–(3): ``w = ½ α (σ − τ) n`` along outward normals, optionally iterated
  with the thickness recomputed after each pass so that the target is met.
* :func:`harmonic_extend` — Section 2.3.1 steps 1–7 (eqs. 8–9).
* :func:`size_from_array`, :func:`size_combine` and :func:`smooth_point_field` —
  Section 2.3.3, eqs. (12)–(13) and the smoothed copy ĥ.

Heavy libraries (igl, the distance and Laplace kernels) load inside functions.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from .errors import InputError, MeshError

CURVATURE_KINDS = ("mean", "gaussian", "min", "max")


# --------------------------------------------------------------------------- helpers

def tag_points(n_points: int, triangles: np.ndarray, tags: np.ndarray | None,
               selected: Iterable[int]) -> np.ndarray:
    """Boolean point mask: the vertices of the triangles whose tag is in ``selected``."""
    sel = list(selected)
    mask = np.zeros(n_points, bool)
    if not sel or tags is None:
        return mask
    tri_mask = np.isin(tags, np.asarray(sel, dtype=tags.dtype))
    mask[triangles[tri_mask].ravel()] = True
    return mask


def point_adjacency(n_points: int, triangles: np.ndarray):
    """Symmetric 0/1 vertex adjacency matrix (CSR) through triangle edges."""
    from scipy.sparse import coo_matrix

    t = np.asarray(triangles, np.int64)
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    a = coo_matrix((np.ones(len(i)), (i, j)), shape=(n_points, n_points)).tocsr()
    a.data[:] = 1.0
    return a


def smooth_point_field(n_points: int, triangles: np.ndarray, values: np.ndarray,
                       iterations: int = 10, relaxation: float = 0.5,
                       mask: np.ndarray | None = None) -> np.ndarray:
    """Local averaging of a point array (the smoothed mesh size ĥ of Section 2.3.3).

    Each iteration replaces a value by ``(1 − λ) v + λ · mean(neighbours)``.  Every
    new value is a convex combination of old ones, so the result stays within
    ``[min v, max v]`` — a smoothed size never goes below the smallest size asked
    for.  ``mask`` limits the points that change (others act as fixed data).
    """
    if not 0.0 < relaxation <= 1.0:
        raise InputError(f"smoothing relaxation {relaxation} must be in (0, 1]")
    if iterations < 0:
        raise InputError(f"smoothing iterations {iterations} must be >= 0")
    v = np.asarray(values, np.float64).copy()
    if iterations == 0 or len(triangles) == 0:
        return v
    a = point_adjacency(n_points, triangles)
    deg = np.asarray(a.sum(1)).ravel()
    active = deg > 0
    if mask is not None:
        active &= np.asarray(mask, bool)
    inv_deg = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    lo, hi = v.min(axis=0), v.max(axis=0)
    for _ in range(int(iterations)):
        avg = (a @ v) * (inv_deg if v.ndim == 1 else inv_deg[:, None])
        new = (1.0 - relaxation) * v + relaxation * avg
        v[active] = new[active]
    # round-off can step an ulp outside the range; the promise is exact
    return np.clip(v, lo, hi)


def fill_invalid(n_points: int, triangles: np.ndarray, values: np.ndarray,
                 valid: np.ndarray) -> np.ndarray:
    """Fill invalid point values by averaging valid neighbours, ring by ring."""
    v = np.asarray(values, np.float64).copy()
    valid = np.asarray(valid, bool).copy()
    if valid.all() or not valid.any():
        return v
    a = point_adjacency(n_points, triangles)
    while not valid.all():
        w = a @ valid.astype(np.float64)
        s = a @ np.where(valid, v, 0.0)
        new = (~valid) & (w > 0)
        if not new.any():
            break  # components with no valid value at all stay as they are
        v[new] = s[new] / w[new]
        valid |= new
    return v


# --------------------------------------------------------------------------- curvature

def _qf_exponents(degree: int) -> list[tuple[int, int, int]]:
    """Exponents (i, j, k) of the monomials x^i y^j z^k of one degree, in a fixed order."""
    return [(i, j, degree - i - j) for i in range(degree, -1, -1) for j in range(degree - i, -1, -1)]


#: the 35 monomials of degree ≤ 4 in three variables, by degree (columns of the moment matrix)
_QF_EXP = [_qf_exponents(d) for d in range(5)]
_QF_OFF = np.cumsum([0] + [len(e) for e in _QF_EXP])
#: _QF_UP[d][k]: column (within degree d + 1) of each degree-d monomial times variable k
_QF_UP = [[np.array([_QF_EXP[d + 1].index(tuple(v + (k == m) for m, v in enumerate(e))) for e in _QF_EXP[d]])
           for k in range(3)] for d in range(4)]
#: basis of the height fit h(x, y) = a x² + b xy + c y² + d x + e y, as (x, y) exponents
_QF_BASIS = ((2, 0), (1, 1), (0, 2), (1, 0), (0, 1))


def _qf_plan():
    """Order in which the local moments x^a y^b z^g (g ≤ 1) are built, each from a parent
    times one frame axis: a + b ≤ 4 without z, ≤ 2 with it (what the 5-term fit needs)."""
    plan = []
    for g in (0, 1):
        if g:
            plan.append(((0, 0, 1), (0, 0, 0), 2))
        for d in range(1, 5 - 2 * g):
            for a in range(d, -1, -1):
                b = d - a
                plan.append(((a, b, g), (a - 1, b, g) if a else (a, b - 1, g), 0 if a else 1))
    return plan


_QF_PLAN = _qf_plan()
_QF_MIN_DET = 1e-13


def _walk_matrix(n: int, F: np.ndarray):
    """Lazy random walk on the vertex graph, P = D⁻¹ (A + I): row-stochastic CSR."""
    from scipy.sparse import csr_matrix

    ids = np.arange(n)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0], ids])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2], ids])
    p = csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    p.sum_duplicates()
    cnt = np.diff(p.indptr)
    mode = os.environ.get("QF_WALK", "row")
    if mode == "row":
        p.data = np.repeat(1.0 / cnt, cnt)
    elif mode == "col":
        p.data = 1.0 / cnt[p.indices]
    elif mode == "sym":
        p.data = 1.0 / np.sqrt(np.repeat(cnt, cnt) * cnt[p.indices])
    return p


def _qf_moments(q: np.ndarray) -> np.ndarray:
    """(n, 35) monomials x^i y^j z^k (degree ≤ 4) of the rows of ``q``."""
    out = np.empty((len(q), int(_QF_OFF[-1])))
    out[:, 0] = 1.0
    for d in range(4):
        prev = out[:, _QF_OFF[d]:_QF_OFF[d + 1]]
        for k in range(3):
            # every monomial of degree d + 1 is reached at least once; later writes repeat it
            out[:, _QF_OFF[d + 1] + _QF_UP[d][k]] = prev * q[:, k:k + 1]
    return out


def _qf_chunk(M: np.ndarray, q: np.ndarray, frame: np.ndarray):
    """Weighted least-squares height fits for one chunk of vertices.

    ``M``: (c, 35) weighted raw moments Σ_j w_ij q_j^α of the neighbourhoods;
    ``q``: (c, 3) the vertices; ``frame``: (c, 3, 3) rows u, v, n.  Returns the fit
    coefficients (c, 5) and the validity of each fit.
    """
    c = len(q)
    # raw moments in the local frame: R[(a, b, g)] = Σ w (u·q_j)^a (v·q_j)^b (n·q_j)^g
    coef = {(0, 0, 0): np.ones((c, 1))}
    R = {(0, 0, 0): M[:, 0].copy()}
    for key, parent, axis in _QF_PLAN:
        deg = sum(key)
        prev, lin = coef[parent], frame[:, axis]
        new = np.zeros((c, len(_QF_EXP[deg])))
        for k in range(3):
            new[:, _QF_UP[deg - 1][k]] += prev * lin[:, k:k + 1]
        coef[key] = new
        R[key] = np.einsum("ij,ij->i", new, M[:, _QF_OFF[deg]:_QF_OFF[deg + 1]])
    # centre on the vertex: S(a, b, g) = Σ w (x_j − x_i)^a (y_j − y_i)^b (z_j − z_i)^g
    lq = np.einsum("ikj,ij->ik", frame, q)            # (x_i, y_i, z_i)
    from math import comb

    pw = [[np.ones(c)] for _ in range(3)]
    for k in range(3):
        for _ in range(4):
            pw[k].append(pw[k][-1] * -lq[:, k])

    def shift(table, axis):
        out = {}
        for key in table:
            s = 0.0
            for t in range(key[axis] + 1):
                src = list(key)
                src[axis] = t
                s = s + comb(key[axis], t) * table[tuple(src)] * pw[axis][key[axis] - t]
            out[key] = s
        return out

    S = shift(shift(shift(R, 0), 1), 2)
    nb = len(_QF_BASIS)
    G = np.empty((c, nb, nb))
    rhs = np.empty((c, nb))
    for p, (a1, b1) in enumerate(_QF_BASIS):
        rhs[:, p] = S[(a1, b1, 1)]
        for r, (a2, b2) in enumerate(_QF_BASIS):
            G[:, p, r] = S[(a1 + a2, b1 + b2, 0)]
    diag = np.einsum("ijj->ij", G)
    with np.errstate(divide="ignore", invalid="ignore"):
        sc = 1.0 / np.sqrt(diag)
        Gn = G * sc[:, :, None] * sc[:, None, :]
        ok = np.all(diag > 0, axis=1) & np.all(np.isfinite(Gn), axis=(1, 2))
    Gn[~ok] = np.eye(nb)
    det = np.linalg.det(Gn)
    ok &= det > _QF_MIN_DET
    Gn[~ok] = np.eye(nb)
    sol = np.linalg.solve(Gn, np.where(ok[:, None], rhs * np.where(ok[:, None], sc, 0.0), 0.0)[:, :, None])[:, :, 0]
    return sol * np.where(ok[:, None], sc, 0.0), ok


def _quadric_curvatures(V: np.ndarray, F: np.ndarray, radius: int, *, chunk: int = 8192):
    """(κ_max, κ_min, valid) from weighted quadric fits of the height over the tangent plane.

    Every vertex i fits h(x, y) = a x² + b xy + c y² + d x + e y to its neighbours j,
    in a frame (u, v, n) at the vertex (n: the walk-averaged angle-weighted normal),
    with weights w_ij = (P^radius)_ij of the lazy random walk P = D⁻¹(A + I): the
    ``radius``-ring, weighted by how often a ``radius``-step walk from i reaches j.  The
    normal equations only need Σ_j w_ij (monomials of degree ≤ 4 of p_j), i.e. the
    monomial matrix diffused ``radius`` times by P — sparse products, no neighbour
    lists — then rotated and centred per vertex.  Curvatures are the eigenvalues of
    the shape operator I⁻¹ II of the fitted graph at the vertex (the slopes d, e are
    kept), signed positive where the surface bends away from n.
    """
    n = len(V)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    h = float(np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).mean())
    if not h > 0:
        return np.zeros(n), np.zeros(n), np.zeros(n, bool)
    q = (V - V[used].mean(axis=0)) / h                  # unit: the average edge
    nrm = vertex_normals_angle(V, F)
    X = np.hstack([_qf_moments(q), nrm])
    P = _walk_matrix(n, F)
    for _ in range(int(radius)):
        X = P @ X
    M, nv = X[:, :-3], X[:, -3:]
    if os.environ.get('QF_NORMAL') == 'own':
        nv = nrm
    ln = np.linalg.norm(nv, axis=1)
    valid = used & (ln > 1e-6)
    nz = np.divide(nv, ln[:, None], out=np.zeros_like(nv), where=ln[:, None] > 0)
    t = np.where(np.abs(nz[:, :1]) < 0.6, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(nz, t)
    lu = np.linalg.norm(u, axis=1, keepdims=True)
    u = np.divide(u, lu, out=np.zeros_like(u), where=lu > 0)
    frame = np.stack([u, np.cross(nz, u), nz], axis=1)
    sol = np.zeros((n, 5))
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        sol[s:e], ok = _qf_chunk(M[s:e], q[s:e], frame[s:e])
        valid[s:e] &= ok
    a, b, c, d, e = sol.T
    E, Fm, G = 1.0 + d * d, d * e, 1.0 + e * e
    w = 1.0 / np.sqrt(1.0 + d * d + e * e)
    L, Mm, N = 2.0 * a * w, b * w, 2.0 * c * w
    det = E * G - Fm * Fm
    H = -(E * N - 2.0 * Fm * Mm + G * L) / (2.0 * det)   # mean curvature, + when bending away from n
    K = (L * N - Mm * Mm) / det
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return (H + root) / h, (H - root) / h, valid


def _discrete_curvatures(V: np.ndarray, F: np.ndarray):
    """(κ_max, κ_min, K) from the discrete operators of Meyer et al.: the cotangent
    mean-curvature normal and the angle defect, both over the mixed Voronoi area."""
    import igl

    from . import topology

    L = igl.cotmatrix(V, F)
    area = np.asarray(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal(), np.float64)
    area = np.where(area > 0, area, np.nan)
    hn = -(L @ V) / (2.0 * area[:, None])                 # = H n (outward n: positive on a sphere)
    nrm = topology.vertex_normals(V, F)
    H = np.sign(np.einsum("ij,ij->i", hn, nrm)) * np.linalg.norm(hn, axis=1)
    K = np.asarray(igl.gaussian_curvature(V, F), np.float64) / area
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root, K


def curvature(points: np.ndarray, triangles: np.ndarray, kind: str = "mean", *,
              absolute: bool = False, radius: int = 5, smooth_iterations: int = 0,
              method: str = "quadric") -> np.ndarray:
    """Point curvature of a triangle surface.

    ``method="quadric"`` (default): ``mean`` = (κ_max + κ_min)/2 and ``min``/``max`` =
    principal curvatures from libigl's quadric fit over a ``radius``-ring
    neighbourhood (smooth, robust to irregular triangles); ``gaussian`` = the
    angle defect divided by the mixed Voronoi area (libigl), with κ_max κ_min on
    boundary vertices where the angle defect is not a curvature.  Signs follow the
    triangles' orientation: positive where the surface bends away from its normal
    (a sphere with outward normals has mean curvature +1/R).  Units: 1/length
    (gaussian: 1/length²).  ``method="discrete"``: the one-ring operators of Meyer
    et al. (cotangent mean-curvature normal, angle defect; κ = H ± √(H² − K)) —
    ~10× faster on large meshes, noisier on irregular ones; boundary vertices are
    filled from their neighbours.
    """
    import igl

    if kind not in CURVATURE_KINDS:
        raise InputError(f"unknown curvature kind {kind!r}", hint="one of " + ", ".join(CURVATURE_KINDS))
    if radius < 1:
        raise InputError(f"curvature radius {radius} must be >= 1 (in average edge lengths)")
    V = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    n = len(V)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    if method not in ("quadric", "discrete"):
        raise InputError(f"unknown curvature method {method!r}", hint="quadric or discrete")
    if method == "discrete":
        kmax, kmin, gauss = _discrete_curvatures(V, F)
        bad = []
    else:
        _pd1, _pd2, kmax, kmin, bad = igl.principal_curvature(V, F, int(radius), True)
        kmax = np.asarray(kmax, np.float64)
        kmin = np.asarray(kmin, np.float64)
    if kind == "gaussian" and method == "discrete":
        val = gauss
    elif kind == "gaussian":
        from . import topology

        defect = np.asarray(igl.gaussian_curvature(V, F), np.float64)
        area = np.asarray(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal(), np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            val = defect / area
        bnd = np.zeros(n, bool)
        be = topology.edge_info(F)
        bnd[be.boundary.ravel()] = True
        val[bnd] = (kmax * kmin)[bnd]
    elif kind == "mean":
        val = 0.5 * (kmax + kmin)
    elif kind == "max":
        val = kmax
    else:
        val = kmin
    valid = np.isfinite(val) & used
    if method == "discrete":
        from . import topology

        valid[topology.edge_info(F).boundary.ravel()] = False
    if len(bad):
        valid[np.asarray(bad, np.int64)] = False
    val = fill_invalid(n, F, np.where(valid, val, 0.0), valid)
    val[~used] = 0.0
    if absolute:
        val = np.abs(val)
    if smooth_iterations:
        val = smooth_point_field(n, F, val, smooth_iterations, 0.5)
    return val


# --------------------------------------------------------------------------- thickness

def _wall(surf_points: np.ndarray, surf_tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices a set of triangles uses and the triangles renumbered into them."""
    used = np.zeros(len(surf_points), bool)
    used[surf_tris.ravel()] = True  # a mask, not np.unique: numpy 2.4's hash unique is slow on millions of ids
    idx = np.flatnonzero(used)
    remap = np.full(len(surf_points), -1, np.int64)
    remap[idx] = np.arange(len(idx))
    return (np.ascontiguousarray(surf_points[idx], np.float64),
            np.ascontiguousarray(remap[surf_tris], np.int64))


def _distance_to(points_query: np.ndarray, surf_points: np.ndarray, surf_tris: np.ndarray,
                 workers: int | None = None) -> np.ndarray:
    from .distance import point_surface_distance

    if len(points_query) == 0:
        return np.zeros(0)
    V, W = _wall(surf_points, surf_tris)
    d, _closest, _face = point_surface_distance(np.ascontiguousarray(points_query, np.float64), V, W,
                                                workers=workers)
    return np.asarray(d, np.float64)


def _shares(sizes: Sequence[int], workers: int) -> list[list[tuple[int, int, int]]]:
    """Split the concatenated queries of all jobs into ``workers`` equal contiguous
    shares: per worker a list of (job, lo, hi).  A job cut between two workers
    costs one extra tree build; uneven jobs on whole workers cost more."""
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    bounds = np.linspace(0, starts[-1], workers + 1).round().astype(np.int64)
    out = []
    for w in range(workers):
        a, b = int(bounds[w]), int(bounds[w + 1])
        out.append([(j, max(a, int(starts[j])) - int(starts[j]), min(b, int(starts[j + 1])) - int(starts[j]))
                    for j in range(len(sizes)) if min(b, int(starts[j + 1])) > max(a, int(starts[j]))])
    return out


#: below this many thickness queries in all, one process (a fork and the shares cost ~10-20 ms)
THICKNESS_PARALLEL_MIN = 20_000


def _distance_jobs(P: np.ndarray, F: np.ndarray, jobs, parallel_min: int | None = None) -> list[np.ndarray]:
    """Distances of the points in each ``need`` mask from the triangles ``wall`` (0 elsewhere).

    libigl's queries run on one core and hold the GIL, so with idle cores
    (``distance.process_workers``) and enough queries the queries of all jobs,
    taken together, are cut into equal shares computed by
    :func:`distance.forked_fill` (the parent one, forked children the others);
    the values are those of a sequential run.  The queries are taken in Morton (Z-curve)
    order: the tree walks of neighbouring points touch the same nodes, which
    keeps a large tree in cache.  On the 1M-triangle sphere pair with its vertex
    and triangle numbering shuffled, one wall's 250k queries took 40 s in vertex
    order and 10 s in Morton order (6-9 s with the coherent original numbering,
    where the order makes no difference).
    """
    from .distance import process_workers

    idx = [np.flatnonzero(need) for _w, need in jobs]
    idx = [i[_morton_order(P[i])] for i in idx]
    sizes = [len(i) for i in idx]
    total = sum(sizes)
    parallel_min = THICKNESS_PARALLEL_MIN if parallel_min is None else parallel_min
    workers = min(process_workers(), 8) if total >= parallel_min and hasattr(os, "fork") else 1
    out = [np.zeros(len(P)) for _ in jobs]
    if workers <= 1:
        for (wall, _need), i, d in zip(jobs, idx, out):
            d[i] = _distance_to(P[i], P, F[wall])
        return out
    import igl  # noqa: F401  once in the parent: imported in each forked child it cost ~0.25 s

    from .distance import forked_fill

    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def run(share, flat):
        for j, lo, hi in share:
            q = idx[j][lo:hi]
            flat[starts[j] + lo:starts[j] + hi, 0] = _distance_to(P[q], P, F[jobs[j][0]], workers=1)

    flat = forked_fill(total, 1, [sh for sh in _shares(sizes, workers) if sh], run)[:, 0]
    for j, (i, d) in enumerate(zip(idx, out)):
        d[i] = flat[starts[j]:starts[j + 1]]
    return out


def _morton_order(X: np.ndarray, bits: int = 10) -> np.ndarray:
    """Permutation putting points in Z-curve order of a 2^bits grid on their bounding box."""
    if len(X) < 2:
        return np.arange(len(X))
    lo = X.min(0)
    ext = float((X.max(0) - lo).max()) or 1.0
    g = np.clip(((X - lo) * ((2 ** bits - 1) / ext)).astype(np.uint64), 0, 2 ** bits - 1)
    code = np.zeros(len(X), np.uint64)
    for k in range(3):  # spread the bits of each coordinate to every third position
        v = g[:, k]
        v = (v | (v << np.uint64(16))) & np.uint64(0x030000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x0300F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x030C30C3)
        v = (v | (v << np.uint64(2))) & np.uint64(0x09249249)
        code |= v << np.uint64(k)
    return np.argsort(code, kind="stable")


def thickness_from_distances(d_ext: np.ndarray, d_int1: np.ndarray,
                             d_int2: np.ndarray | None = None) -> np.ndarray:
    """Eq. (10) (one internal wall) or eq. (11) (two internal walls and a septum).

    Each argument is the unsigned distance of a point from the external wall and
    from the internal wall(s); the distance of a point from the wall it lies on is 0.
    """
    if d_int2 is None:
        return np.maximum(d_ext, d_int1)                                     # eq. (10)
    d_int = np.minimum(d_int1, d_int2)                                       # distance from T_INT1 ∪ T_INT2
    return np.maximum(np.minimum(np.maximum(d_int1, d_int2), d_ext), d_int)  # eq. (11)


@dataclass
class ThicknessResult:
    thickness: np.ndarray        # (n,) on every point
    tagged: np.ndarray           # (n,) bool: points of T = T_EXT ∪ T_INT (eq. 10/11 directly)
    extended: np.ndarray         # (n,) bool: points defined by projection / harmonic extension
    info: dict = field(default_factory=dict)


def _boundary_edges_between(triangles: np.ndarray, in_t: np.ndarray) -> np.ndarray:
    """Edges shared by a triangle in ``in_t`` and one outside it (the common ring Γ)."""
    from . import topology

    he = topology.halfedges(triangles)
    owner_in = np.repeat(in_t, 3)
    lo = np.minimum(he[:, 0], he[:, 1])
    hi = np.maximum(he[:, 0], he[:, 1])
    n = int(triangles.max()) + 1 if len(triangles) else 1
    key = lo * n + hi
    k_in = np.unique(key[owner_in])
    k_out = np.unique(key[~owner_in])
    common = np.intersect1d(k_in, k_out, assume_unique=True)
    return np.stack([common // n, common % n], 1)


def project_from_edges(query: np.ndarray, points: np.ndarray, edges: np.ndarray,
                       values: np.ndarray) -> np.ndarray:
    """Value at the nearest point of a set of segments (linear along each segment).

    The segment is the one libigl's AABB walk returns with the closest point
    (before: the nearest of 8 KD-tree candidates by midpoint, which imported
    scipy.spatial, 0.12-0.25 s of a 75k-triangle biventricular command; the
    values came out identical on the bundled LV and biventricular walls and on
    33k/75k-triangle samples).
    """
    from .distance import point_polyline_distance

    vals = np.asarray(values, np.float64)
    if len(query) == 0:
        return np.zeros((0,) + vals.shape[1:])
    edges = np.ascontiguousarray(edges, np.int64)
    _d, closest, seg = point_polyline_distance(np.ascontiguousarray(query, np.float64),
                                               np.ascontiguousarray(points, np.float64), edges,
                                               return_index=True)
    closest = np.asarray(closest, np.float64)
    a, b = points[edges[seg, 0]], points[edges[seg, 1]]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.divide(np.einsum("ij,ij->i", closest - a, ab), L2, out=np.zeros(L2.shape), where=L2 > 0)
    t = np.clip(t, 0.0, 1.0)
    va, vb = vals[edges[seg, 0]], vals[edges[seg, 1]]
    if vals.ndim == 1:
        return (1 - t) * va + t * vb
    return (1 - t)[:, None] * va + t[:, None] * vb


def surface_thickness(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray,
                      internal: Sequence[int], external: Sequence[int],
                      internal2: Sequence[int] = (), extend: str = "project") -> ThicknessResult:
    """Section 2.3.2: the thickness τ on every point of a tagged wall surface.

    Steps 1–3 compute the unsigned distances of the points of T = T_EXT ∪ T_INT
    from the walls and combine them with eq. (10) or (11); the distance of a point
    from the wall it lies on is zero, so only the non-trivial distances are
    queried.  Step 4 defines τ on Σ \\ T by projecting the value at the nearest
    point of ∂T (``extend="project"``) or by a harmonic extension with τ fixed on
    T (``extend="harmonic"``, Section 2.3.1).
    """
    if extend not in ("project", "harmonic"):
        raise InputError(f"unknown extension {extend!r}", hint="project or harmonic")
    P = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    tags = np.asarray(tags)
    n = len(P)
    groups = {"internal": list(internal), "internal2": list(internal2), "external": list(external)}
    seen: dict[int, str] = {}
    for name, ts in groups.items():
        for t in ts:
            if t in seen and seen[t] != name:
                raise InputError(f"tag {t} is given both as {seen[t]} and {name}")
            seen[t] = name
    tri_i1 = np.isin(tags, internal)
    tri_i2 = np.isin(tags, list(internal2)) if internal2 else np.zeros(len(F), bool)
    tri_e = np.isin(tags, external)
    for name, m in (("internal", tri_i1), ("external", tri_e)) + ((("internal2", tri_i2),) if internal2 else ()):
        if not m.any():
            raise InputError(f"the {name} wall (tags {', '.join(map(str, groups[name]))}) has no triangles")
    on_i1, on_i2, on_e = (np.zeros(n, bool) for _ in range(3))
    on_i1[F[tri_i1].ravel()] = True
    on_i2[F[tri_i2].ravel()] = True
    on_e[F[tri_e].ravel()] = True
    in_T = on_i1 | on_i2 | on_e

    two = bool(internal2)
    if not two:
        jobs = [(tri_e, in_T & ~on_e), (tri_i1, in_T & ~on_i1)]
    else:
        # which distances eq. (11) needs: D_EXT on the internal walls, the other
        # internal wall on each internal wall (septum), both on the external wall
        jobs = [(tri_e, in_T & ~on_e & (on_i1 | on_i2)), (tri_i1, in_T & ~on_i1), (tri_i2, in_T & ~on_i2)]
    dists = _distance_jobs(P, F, jobs)
    tau_T = thickness_from_distances(*dists)
    tau = np.where(in_T, tau_T, 0.0)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    rest = used & ~in_T
    info = {"tagged_points": int(in_T.sum()), "extended_points": int(rest.sum())}
    if rest.any():
        in_t_tri = tri_i1 | tri_i2 | tri_e
        if extend == "project":
            edges = _boundary_edges_between(F, in_t_tri)
            if len(edges) == 0:
                raise MeshError("the untagged part of the surface does not touch the internal/external walls; "
                                "cannot project the thickness onto it")
            idx = np.flatnonzero(rest)
            tau[idx] = project_from_edges(P[idx], P, edges, tau)
        else:
            region = np.zeros(n, bool)
            region[F[~in_t_tri].ravel()] = True
            fixed = np.flatnonzero(in_T & region)
            _require_dirichlet_everywhere(n, F[~in_t_tri], region, fixed, "thickness extension")
            sol = dirichlet_solve(P, F[~in_t_tri], fixed, tau[fixed], region=region)[:, 0]
            tau[rest] = sol[rest]
    return ThicknessResult(tau, in_T, rest, info)


# --------------------------------------------------------------------------- thickening

def outward_check(points: np.ndarray, triangles: np.ndarray, *, topology_known: bool = False) -> list[str]:
    """Problems that make 'outward normal' undefined or wrong (empty list when fine).

    The surface must be manifold, closed and consistently oriented, with normals
    pointing out of the enclosed material: the validation's ``outward`` rule
    (positive signed volume per closed component, negative when nested inside an
    odd number of others: a cavity, a shell's inner wall).  ``topology_known``:
    the caller has already checked manifold / closed / oriented (same triangles).
    """
    from .mesh import Surface
    from .validate import failures

    reqs = ["outward"] if topology_known else ["manifold", "closed", "oriented", "outward"]
    return failures(Surface(points, triangles), reqs)


def vertex_normals_angle(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit angle-weighted vertex normals (libigl); 0 on unreferenced vertices."""
    import igl

    n = np.asarray(igl.per_vertex_normals(np.ascontiguousarray(points, np.float64),
                                          np.ascontiguousarray(triangles, np.int64),
                                          igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE), np.float64)
    n[~np.all(np.isfinite(n), axis=1)] = 0.0
    return n


def thickening_displacement(points: np.ndarray, triangles: np.ndarray, tau: np.ndarray,
                            sigma: float, alpha: float = 1.0, *, invert: bool = False,
                            movable: np.ndarray | None = None,
                            normals: np.ndarray | None = None) -> np.ndarray:
    """Eqs. (2)–(3): ``w = ½ α (σ − τ) n`` where τ < σ (τ > σ with ``invert``), 0 elsewhere.

    ``n`` is the angle-weighted vertex normal: at a crease (an RV horn, a base
    edge) it bisects the sides, where an area-weighted normal leans towards the
    larger triangles; measured on the biventricular sample it lets the iteration
    reach σ without thinning any point.
    """
    tau = np.asarray(tau, np.float64)
    nrm = vertex_normals_angle(points, triangles) if normals is None else normals
    sel = (tau > sigma) if invert else (tau < sigma)
    if movable is not None:
        sel &= np.asarray(movable, bool)
    w = np.zeros_like(points)
    w[sel] = 0.5 * alpha * (sigma - tau[sel])[:, None] * nrm[sel]
    return w


@dataclass
class ThickeningResult:
    points: np.ndarray
    passes: int
    history: list        # min τ over the thin (or thick) region after each pass, when measured
    moved: np.ndarray    # (n,) bool


def thicken_points(points: np.ndarray, triangles: np.ndarray, tau: np.ndarray, sigma: float,
                   alpha: float = 1.0, *, invert: bool = False, movable: np.ndarray | None = None,
                   iterations: int = 1, recompute=None, tolerance: float = 0.01) -> ThickeningResult:
    """Section 2.1.4 with optional iteration.

    One pass is the paper's algorithm.  With ``iterations > 1`` and a ``recompute``
    callback (points -> τ), the thickness is measured again after each pass and the
    warp re-applied to the points still below σ (above σ with ``invert``), until
    they are all within ``tolerance``·σ of it: the normal displacement of the paper
    does not reach σ in one pass where the wall's two sides are not parallel.
    """
    if sigma <= 0:
        raise InputError(f"--min {sigma}: the thickness threshold must be positive")
    if iterations < 1:
        raise InputError(f"--iterations {iterations} must be >= 1")
    if iterations > 1 and recompute is None:
        raise InputError("iterating needs the thickness recomputed after each pass",
                         hint="give --internal/--external tags")
    P = np.asarray(points, np.float64).copy()
    tau = np.asarray(tau, np.float64)
    moved = np.zeros(len(P), bool)
    history = []
    passes = 0
    best = None  # (worst gap, points, passes, moved) of the best pass so far
    gain = np.ones(len(P))  # per-point step multiplier learnt from the previous pass
    for k in range(int(iterations)):
        w = thickening_displacement(P, triangles, tau, sigma, alpha, invert=invert, movable=movable)
        w *= gain[:, None]
        active = np.any(w != 0, axis=1)
        if not active.any():
            break
        P = P + w
        moved = moved | active
        passes += 1
        if recompute is not None:
            old_tau = tau
            tau = np.asarray(recompute(P), np.float64)
            # a pass should change τ by α(σ − τ) (both sides move ½ of it); where it
            # changed less (a crease, sides not parallel) the next step is longer
            expect = alpha * (sigma - old_tau) * gain
            ok = active & (np.abs(expect) > 1e-3 * sigma)
            ratio = np.divide(tau - old_tau, expect, out=np.ones(len(P)), where=ok)
            gain[ok] = np.clip(gain[ok] / np.clip(ratio[ok], 0.25, 2.0), 0.5, 4.0)
            history.append(float(tau[moved].max() if invert else tau[moved].min()))
            short = (tau[moved] - sigma) if invert else (sigma - tau[moved])
            gap = float(short.max())
            deficit = float(np.maximum(short - tolerance * sigma, 0.0).sum())
            if best is not None and deficit >= best[0]:
                # no progress (a crease or a narrow cavity limits the normal warp):
                # keep the best pass rather than folding the surface further
                P, passes, moved = best[1], best[2], best[3]
                history[-1] = best[4]
                break
            best = (deficit, P, passes, moved, history[-1])
            if gap <= tolerance * sigma:
                break
    return ThickeningResult(P, passes, history, moved)


# --------------------------------------------------------------------------- harmonic extension

def _require_dirichlet_everywhere(n: int, tris: np.ndarray, region: np.ndarray, fixed: np.ndarray, what: str):
    """Every connected piece of the domain must touch a Dirichlet point (else it is singular)."""
    from . import topology

    if len(tris) == 0:
        return
    ncomp, lab = topology.vertex_components(n, tris)
    has = np.zeros(ncomp, bool)
    has[lab[fixed]] = True
    pts = np.flatnonzero(region)
    bad = pts[~has[lab[pts]]]
    if bad.size:
        _undetermined(bad, what)


def _undetermined(bad: np.ndarray, what: str):
    raise MeshError(f"{what}: a part of the domain ({bad.size} points, e.g. point {int(bad[0])}) "
                    "touches no region with known values or Dirichlet ring: the solution is undefined there",
                    hint="add its tag to the known/zero tags or impose a ring value")


def dirichlet_solve(points: np.ndarray, triangles: np.ndarray, fixed_ids: np.ndarray, fixed_values: np.ndarray,
                    region: np.ndarray | None = None, robust: bool = True) -> np.ndarray:
    """Δφ = 0 on the triangles given, φ fixed on ``fixed_ids``, natural (homogeneous
    Neumann) conditions on every other boundary; returns (n, d).  The shared
    Laplace–Beltrami kernel (``cardiomesh_cli.laplace``): one factorisation, all
    components."""
    from .laplace import LaplaceBeltrami

    vals = np.asarray(fixed_values, np.float64).reshape(len(fixed_ids), -1)
    out = LaplaceBeltrami(points, triangles, robust=robust).solve(fixed_ids, vals, region=region)
    return np.asarray(out, np.float64).reshape(len(points), -1)


@dataclass
class RingCondition:
    """A Dirichlet condition on a boundary ring: ``value`` None means 0 (--dirichlet-rings)."""

    label: str
    vertices: np.ndarray
    value: np.ndarray | None = None


@dataclass
class ExtensionResult:
    values: np.ndarray      # (n, d)
    domain: np.ndarray      # (n,) bool: points solved for (Σ_* interior + Neumann rings)
    dirichlet: np.ndarray   # (n,) bool: all fixed points (Γ_T, Γ_DIR, T, T_*)
    info: dict = field(default_factory=dict)


def harmonic_extend(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, values: np.ndarray,
                    from_tags: Sequence[int], zero_tags: Sequence[int] = (),
                    rings: Sequence[RingCondition] = (), robust: bool = True) -> ExtensionResult:
    """Section 2.3.1, steps 1–7.

    ``values`` (n, d) are known on the points of the ``from_tags`` triangles (T).
    Σ_* = Σ \\ T \\ T_*; Dirichlet on Γ_T = ∂T ∩ ∂Σ_* (the known values), 0 on the
    points of the ``zero_tags`` (T_*, eq. 9) and hence on their rings, the given
    constants on the chosen boundary rings (Γ_DIR), homogeneous Neumann on the
    other rings (Γ_NEU).  One factorisation, one solve per component (eq. 8).
    """
    P = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    n = len(P)
    vals = np.asarray(values, np.float64).reshape(n, -1)
    d = vals.shape[1]
    tags = np.asarray(tags)
    overlap = set(from_tags) & set(zero_tags)
    if overlap:
        raise InputError(f"tag {sorted(overlap)[0]} is both a known tag and a zero tag")
    tri_known = np.isin(tags, list(from_tags))
    tri_zero = np.isin(tags, list(zero_tags)) if zero_tags else np.zeros(len(F), bool)
    if not tri_known.any():
        raise InputError("the known tags have no triangles")
    tri_dom = ~tri_known & ~tri_zero                                   # steps 1 and 3
    known = np.zeros(n, bool)
    known[F[tri_known].ravel()] = True
    zero = np.zeros(n, bool)
    zero[F[tri_zero].ravel()] = True
    domain = np.zeros(n, bool)
    domain[F[tri_dom].ravel()] = True
    out = vals.copy()
    out[zero & ~known] = 0.0                                          # eq. (9), T_*
    fixed_val = np.full((n, d), np.nan)
    fixed_val[known] = vals[known]                                    # Γ_T (and T itself)
    fixed_val[zero & ~known] = 0.0                                    # rings of T_* (step 3)
    info = {"known_points": int(known.sum()), "zero_points": int((zero & ~known).sum()),
            "rings": {}}
    for rc in rings:                                                  # steps 4–5
        vid = np.asarray(rc.vertices, np.int64)
        if known[vid].all() or (zero[vid] & ~domain[vid]).all():
            raise InputError(f"ring {rc.label} lies in the known or zero region; its condition would have no effect")
        val = np.zeros(d) if rc.value is None else np.broadcast_to(np.asarray(rc.value, np.float64), (d,))
        clash = vid[known[vid] | (zero[vid])]
        if clash.size and not np.allclose(fixed_val[clash], val):
            raise InputError(f"ring {rc.label} touches the known or zero region (point {int(clash[0])}), "
                             "where a different value is already imposed")
        free = vid[~known[vid] & ~zero[vid]]
        fixed_val[free] = val
        info["rings"][rc.label] = {"points": int(len(vid)), "value": val.tolist()}
    is_fixed = ~np.isnan(fixed_val[:, 0])
    solve_pts = domain & ~is_fixed
    info["solved_points"] = int(solve_pts.sum())
    if solve_pts.any():
        from .laplace import LaplaceBeltrami

        fixed_ids = np.flatnonzero(is_fixed & domain)
        # the operator of Σ_* only (its triangles): natural (Neumann) conditions on its free rings
        lb = LaplaceBeltrami(P, F[tri_dom], robust=robust)
        sol = lb.solve(fixed_ids, fixed_val[fixed_ids]).reshape(n, d)
        if len(lb.unconstrained):   # a piece of Σ_* with no Dirichlet point (the solve left it 0)
            _undetermined(lb.unconstrained, "harmonic extension")
        out[solve_pts] = sol[solve_pts]
    # the imposed values are kept bit-exact (never let the solver round them)
    fixed_dom = is_fixed & domain
    out[fixed_dom] = fixed_val[fixed_dom]
    return ExtensionResult(out, solve_pts, is_fixed | known | zero, info)


# --------------------------------------------------------------------------- mesh size

@dataclass
class SizeTerm:
    """One term of eq. (12): h = max{m, min{α f^β + γ, M}}."""

    array: str
    alpha: float = 1.0
    beta: float = 1.0
    gamma: float = 0.0
    min: float = 0.0
    max: float = float("inf")

    def describe(self) -> str:
        return (f"{self.array}: alpha={self.alpha:g}, beta={self.beta:g}, gamma={self.gamma:g}, "
                f"min={self.min:g}, max={self.max:g}")


SIZE_TERM_KEYS = ("alpha", "beta", "gamma", "min", "max")


def parse_size_term(text: str) -> SizeTerm:
    """``"F:alpha=0.3,beta=-0.5,min=0.3,max=2"`` -> SizeTerm (defaults: the paper's)."""
    name, _, params = str(text).partition(":")
    name = name.strip()
    if not name:
        raise InputError(f"--term {text!r}: no array name", hint='use "ARRAY:alpha=1,beta=1,gamma=0,min=0,max=inf"')
    term = SizeTerm(name)
    for part in params.split(","):
        part = part.strip()
        if not part:
            continue
        key, eq, value = part.partition("=")
        key = key.strip().lower()
        if not eq or key not in SIZE_TERM_KEYS:
            raise InputError(f"--term {text!r}: {part!r} is not one of {', '.join(k + '=V' for k in SIZE_TERM_KEYS)}")
        try:
            setattr(term, key, float(value))
        except ValueError:
            raise InputError(f"--term {text!r}: {key}={value!r} is not a number") from None
    check_size_parameters(term)
    return term


def check_size_parameters(term: SizeTerm) -> None:
    for k in SIZE_TERM_KEYS:
        v = getattr(term, k)
        if np.isnan(v) or (k != "max" and not np.isfinite(v)):
            raise InputError(f"{term.array}: {k}={v} is not a finite number")
    if term.max <= 0:
        raise InputError(f"{term.array}: max={term.max:g} must be positive (mesh sizes are positive lengths)")
    if term.min < 0:
        raise InputError(f"{term.array}: min={term.min:g} must be >= 0")
    if term.min > term.max:
        raise InputError(f"{term.array}: min={term.min:g} is larger than max={term.max:g}")


def size_from_array(f: np.ndarray, term: SizeTerm) -> np.ndarray:
    """Eq. (12) on the values ``f``; raises InputError on values it cannot raise to β."""
    check_size_parameters(term)
    f = np.asarray(f, np.float64)
    beta = term.beta
    if beta != 1.0:
        if not float(beta).is_integer() and (f < 0).any():
            i = int(np.flatnonzero(f < 0)[0])
            raise InputError(f"array {term.array!r} has negative values (e.g. {f[i]:g} at point {i}) "
                             f"and beta={beta:g} is fractional", hint="use its absolute value (e.g. curvature --absolute)")
        if beta < 0 and (f == 0).any():
            i = int(np.flatnonzero(f == 0)[0])
            if not np.isfinite(term.max) or term.alpha <= 0:
                raise InputError(f"array {term.array!r} is 0 at point {i} and beta={beta:g} is negative: infinite size",
                                 hint="set max=M to bound it")
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        raw = term.alpha * np.power(f, beta) + term.gamma if beta != 1.0 else term.alpha * f + term.gamma
    raw = np.where(np.isnan(raw), -np.inf, raw)
    h = np.maximum(term.min, np.minimum(raw, term.max))
    bad = ~np.isfinite(h) | (h <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{term.describe()} gives a non-positive or infinite size at {int(bad.sum())} points "
                         f"(e.g. {h[i]:g} at point {i}, where {term.array}={f[i]:g})",
                         hint="raise min=, or change alpha/beta/gamma")
    return h


def size_combine(fields: Sequence[np.ndarray], terms: Sequence[SizeTerm]) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (13): the pointwise minimum of the terms' sizes; also which term won."""
    if not terms:
        raise InputError("no --term given")
    hs = np.vstack([size_from_array(f, t) for f, t in zip(fields, terms)])
    which = np.argmin(hs, axis=0)
    return hs[which, np.arange(hs.shape[1])], which


__all__ = [
    "CURVATURE_KINDS", "tag_points", "point_adjacency", "smooth_point_field", "fill_invalid",
    "curvature", "thickness_from_distances", "surface_thickness", "ThicknessResult", "project_from_edges",
    "outward_check", "thickening_displacement", "thicken_points", "ThickeningResult",
    "RingCondition", "ExtensionResult", "harmonic_extend",
    "SizeTerm", "parse_size_term", "check_size_parameters", "size_from_array", "size_combine",
]
