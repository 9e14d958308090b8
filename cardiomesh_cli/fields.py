"""Point fields on surfaces: curvature, thickness, thickening, mesh size, smoothing.

The algorithms of Fedele & Quarteroni as plain functions on numpy arrays, so that
plugins and pipelines share one implementation:

* :func:`curvature` — mean / Gaussian / principal curvatures (vectorised quadric
  fit; libigl's fit or the discrete operators on request), signed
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


#: the 35 monomials of degree ≤ 4 in three variables, by degree (the columns of the moments)
_QF_EXP = [_qf_exponents(d) for d in range(5)]
_QF_ALL = [e for d in range(5) for e in _QF_EXP[d]]
_QF_NM = len(_QF_ALL)
_QF_OFF = np.cumsum([0] + [len(e) for e in _QF_EXP])
#: _QF_UP[d][k]: position (within degree d + 1) of each degree-d monomial times variable k
_QF_UP = [[np.array([_QF_EXP[d + 1].index(tuple(v + (k == m) for m, v in enumerate(e))) for e in _QF_EXP[d]])
           for k in range(3)] for d in range(4)]
assert all((_QF_UP[d][0] == np.arange(len(_QF_EXP[d]))).all() for d in range(4))
_QF_BINOM = [[1.0], [1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 3.0, 3.0, 1.0], [1.0, 4.0, 6.0, 4.0, 1.0]]   # C(e, t)
#: a fit is singular below this determinant of its unit-diagonal normal matrix
_QF_MIN_DET = 1e-13


def _qf_moments(rt: np.ndarray) -> np.ndarray:
    """(35, c) monomials x^i y^j z^k (degree ≤ 4) of the columns of ``rt`` (3, c)."""
    m = np.empty((_QF_NM, rt.shape[1]))
    m[0] = 1.0
    for d in range(4):
        prev = m[_QF_OFF[d]:_QF_OFF[d + 1]]
        for k in range(3):                  # each monomial of degree d + 1 is reached at least once
            m[_QF_OFF[d + 1] + _QF_UP[d][k]] = prev * rt[k]
    return m


def _qf_frame(nv: np.ndarray):
    """Orthonormal frames (3 axes u, v, n; 3 components; c) from normal vectors nv (3, c),
    and whether nv had a direction."""
    ln = np.sqrt(np.einsum("kc,kc->c", nv, nv))
    ok = ln > 1e-6
    nz = nv / np.where(ok, ln, 1.0)
    # u = n × e_x, or n × e_y where n is close to e_x
    ax = np.abs(nz[0]) < 0.6
    u = np.stack([np.where(ax, 0.0, -nz[2]), np.where(ax, nz[2], 0.0), np.where(ax, -nz[1], nz[0])])
    lu = np.sqrt(np.einsum("kc,kc->c", u, u))
    u /= np.where(lu > 0, lu, 1.0)
    v = np.stack([nz[1] * u[2] - nz[2] * u[1], nz[2] * u[0] - nz[0] * u[2], nz[0] * u[1] - nz[1] * u[0]])
    return np.stack([u, v, nz]), ok


def _qf_walk(F: np.ndarray, n: int):
    """The lazy random walk P = D⁻¹(A + I) on the vertex graph (row-stochastic CSR)."""
    from scipy.sparse import identity

    p = (point_adjacency(n, F) + identity(n, format="csr")).tocsr()
    cnt = np.diff(p.indptr)
    p.data = np.repeat(1.0 / cnt, cnt)
    return p


def _qf_raise(C: np.ndarray, lin: np.ndarray, d: int) -> np.ndarray:
    """Coefficients of p(x)·(lin·x) for the stacked degree-(d−1) polynomials C (p, n_{d−1}, c)."""
    up = _QF_UP[d - 1]
    m = C.shape[1]
    out = np.empty((C.shape[0], len(_QF_EXP[d]), C.shape[2]))
    np.multiply(C, lin[0], out=out[:, :m])          # x·(monomial) keeps the order: the leading m rows
    out[:, m:] = 0.0
    out[:, up[1]] += C * lin[1]
    out[:, up[2]] += C * lin[2]
    return out


def _qf_chunk(Mt: np.ndarray, r: np.ndarray, frame: np.ndarray):
    """Weighted least-squares height fits for a chunk of c vertices.

    ``Mt``: (35, c) weighted moments Σ_j w_ij r_j^α of the neighbourhoods; ``r``:
    (3, c) the vertices; ``frame``: (3, 3, c) the axes u, v, n.  Returns the fit
    coefficients a, b, c, d, e (each (c,)) and whether each fit is regular.
    """
    c = r.shape[1]
    # raw moments in the local frame, R[(a, b, g)] = Σ w (u·r_j)^a (v·r_j)^b (n·r_j)^g:
    # the coefficients (over the global monomials) of (u·x)^a (v·x)^b for a + b = d,
    # stacked by a, are raised degree by degree; g = 1 multiplies those by n·x
    u, v, nz = frame
    R = {(0, 0, 0): Mt[0]}
    C = np.ones((1, 1, c))                          # degree 0: the polynomial 1
    for d in range(1, 5):
        if d <= 3:                                  # (a, b, 1) with a + b = d − 1
            D = _qf_raise(C, nz, d)
            Rd = np.einsum("pnc,nc->pc", D, Mt[_QF_OFF[d]:_QF_OFF[d + 1]])
            for a in range(d):
                R[a, d - 1 - a, 1] = Rd[d - 1 - a]
        Cn = np.empty((d + 1, len(_QF_EXP[d]), c))
        Cn[:d] = _qf_raise(C, u, d)                 # (a, b) from (a − 1, b)
        Cn[d] = _qf_raise(C[-1:], v, d)[0]          # (0, d) from (0, d − 1)
        C = Cn
        Rd = np.einsum("pnc,nc->pc", C, Mt[_QF_OFF[d]:_QF_OFF[d + 1]])
        for a in range(d + 1):
            R[d - a, a, 0] = Rd[a]
    # centred on the vertex: S(a, b, g) = Σ w (x_j − x_i)^a (y_j − y_i)^b (z_j − z_i)^g,
    # one axis at a time (binomial shifts)
    lq = -np.einsum("kmc,mc->kc", frame, r)
    S = R
    for ax in range(3):
        pw = [None, lq[ax]]
        for m in range(2, 5):
            pw.append(pw[-1] * lq[ax])
        out = {}
        for key, s in S.items():
            e = key[ax]
            for t in range(e):
                src = key[:ax] + (t,) + key[ax + 1:]
                s = s + _QF_BINOM[e][t] * (S[src] * pw[e - t])
            out[key] = s
        S = out
    # normal equations [[A, B], [Bᵀ, C]] (a b c | d e) = (r1 | r2), solved by eliminating d, e
    A00, A01, A02, A12, A22 = S[4, 0, 0], S[3, 1, 0], S[2, 2, 0], S[1, 3, 0], S[0, 4, 0]
    A11 = A02
    B00, B01, B11, B21 = S[3, 0, 0], S[2, 1, 0], S[1, 2, 0], S[0, 3, 0]
    B10, B20 = B01, B11
    c11, c12, c22 = S[2, 0, 0], S[1, 1, 0], S[0, 2, 0]
    r10, r11, r12, r20, r21 = S[2, 0, 1], S[1, 1, 1], S[0, 2, 1], S[1, 0, 1], S[0, 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        detc = c11 * c22 - c12 * c12
        i11, i12, i22 = c22 / detc, -c12 / detc, c11 / detc
        K = [(Bi0 * i11 + Bi1 * i12, Bi0 * i12 + Bi1 * i22) for Bi0, Bi1 in ((B00, B01), (B10, B11), (B20, B21))]
        Bt = ((B00, B01), (B10, B11), (B20, B21))
        Am = ((A00, A01, A02), (A01, A11, A12), (A02, A12, A22))
        s_ = [[Am[p][q] - K[p][0] * Bt[q][0] - K[p][1] * Bt[q][1] for q in range(3)] for p in range(3)]
        t_ = [rp - K[p][0] * r20 - K[p][1] * r21 for p, rp in enumerate((r10, r11, r12))]
        m00 = s_[1][1] * s_[2][2] - s_[1][2] * s_[1][2]
        m01 = s_[0][2] * s_[1][2] - s_[0][1] * s_[2][2]
        m02 = s_[0][1] * s_[1][2] - s_[0][2] * s_[1][1]
        m11 = s_[0][0] * s_[2][2] - s_[0][2] * s_[0][2]
        m12 = s_[0][1] * s_[0][2] - s_[0][0] * s_[1][2]
        m22 = s_[0][0] * s_[1][1] - s_[0][1] * s_[0][1]
        dets = s_[0][0] * m00 + s_[0][1] * m01 + s_[0][2] * m02
        qa = (m00 * t_[0] + m01 * t_[1] + m02 * t_[2]) / dets
        qb = (m01 * t_[0] + m11 * t_[1] + m12 * t_[2]) / dets
        qc = (m02 * t_[0] + m12 * t_[1] + m22 * t_[2]) / dets
        u0 = r20 - B00 * qa - B10 * qb - B20 * qc
        u1 = r21 - B01 * qa - B11 * qb - B21 * qc
        qd = i11 * u0 + i12 * u1
        qe = i12 * u0 + i22 * u1
        # regular: the unit-diagonal normal matrix has det(C)·det(Schur) / Π diag above the bound
        diag = A00 * A11 * A22 * c11 * c22
        ok = (diag > 0) & (detc * dets > _QF_MIN_DET * diag)
    sol = np.stack([qa, qb, qc, qd, qe])
    ok &= np.all(np.isfinite(sol), axis=0)
    return sol, ok


def _quadric_curvatures(V: np.ndarray, F: np.ndarray, radius: int, *, chunk: int = 4096):
    """(κ_max, κ_min, valid) from weighted quadric fits of the height over the tangent plane.

    Every vertex i fits h(x, y) = a x² + b xy + c y² + d x + e y to its neighbours j in
    a frame (u, v, n) at the vertex, n the walk-averaged angle-weighted normal, with
    weights w_ij = (P^radius)_ij of the lazy random walk P = D⁻¹(A + I): the
    ``radius``-ring, weighted by how likely a ``radius``-step walk from i ends at j.
    The normal equations only need Σ_j w_ij (monomials of degree ≤ 4 of p_j): the
    monomial matrix diffused ``radius`` times by P — sparse products, no neighbour
    lists — then rotated into the frame and centred on the vertex.  The curvatures
    are the eigenvalues of the shape operator I⁻¹ II of the fitted graph at the
    vertex (slopes d, e kept), positive where the surface bends away from n.
    """
    n = len(V)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    sample = F[:: max(1, len(F) // 65536)]
    h = float(np.linalg.norm(V[sample] - V[np.roll(sample, 1, axis=1)], axis=2).mean()) if len(F) else 0.0
    if not h > 0:
        return np.zeros(n), np.zeros(n), np.zeros(n, bool)
    rt = np.ascontiguousarray(((V - V[used].mean(axis=0)) / h).T)   # (3, n), unit: the average edge
    X = np.empty((n, _QF_NM + 3))
    for s in range(0, n, chunk):
        X[s:s + chunk, :_QF_NM] = _qf_moments(rt[:, s:s + chunk]).T
    X[:, _QF_NM:] = vertex_normals_angle(V, F)
    P = _qf_walk(F, n)
    for _ in range(int(radius)):
        X = P @ X
    kmax, kmin, valid = np.zeros(n), np.zeros(n), used.copy()
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        Xc = X[s:e]
        frame, ok = _qf_frame(np.ascontiguousarray(Xc[:, _QF_NM:].T))
        (qa, qb, qc, qd, qe), fit = _qf_chunk(np.ascontiguousarray(Xc[:, :_QF_NM].T), rt[:, s:e], frame)
        ok &= fit
        # shape operator I⁻¹ II of the graph z = h(x, y) at the origin
        E, Fm, G = 1.0 + qd * qd, qd * qe, 1.0 + qe * qe
        w = 1.0 / np.sqrt(1.0 + qd * qd + qe * qe)
        L, Mm, N = 2.0 * qa * w, qb * w, 2.0 * qc * w
        det = E * G - Fm * Fm
        H = -(E * N - 2.0 * Fm * Mm + G * L) / (2.0 * det)   # mean curvature, + bending away from n
        K = (L * N - Mm * Mm) / det
        root = np.sqrt(np.maximum(H * H - K, 0.0))
        kmax[s:e] = np.where(ok, (H + root) / h, 0.0)
        kmin[s:e] = np.where(ok, (H - root) / h, 0.0)
        valid[s:e] &= ok
    return kmax, kmin, valid


def _angle_defect_curvature(V: np.ndarray, F: np.ndarray):
    """(K, area): Gaussian curvature as the angle defect over the mixed Voronoi area
    (libigl), and that area (NaN where not positive: K is then NaN, not a curvature)."""
    import igl

    area = np.asarray(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal(), np.float64)
    area = np.where(area > 0, area, np.nan)
    return np.asarray(igl.gaussian_curvature(V, F), np.float64) / area, area


def _discrete_curvatures(V: np.ndarray, F: np.ndarray):
    """(κ_max, κ_min, K) from the discrete operators of Meyer et al.: the cotangent
    mean-curvature normal and the angle defect, both over the mixed Voronoi area."""
    import igl

    from . import topology

    L = igl.cotmatrix(V, F)
    K, area = _angle_defect_curvature(V, F)
    hn = -(L @ V) / (2.0 * area[:, None])                 # = H n (outward n: positive on a sphere)
    nrm = topology.vertex_normals(V, F)
    H = np.sign(np.einsum("ij,ij->i", hn, nrm)) * np.linalg.norm(hn, axis=1)
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root, K


CURVATURE_METHODS = ("quadric", "libigl", "discrete")


def curvature(points: np.ndarray, triangles: np.ndarray, kind: str = "mean", *,
              absolute: bool = False, radius: int = 5, smooth_iterations: int = 0,
              method: str = "quadric") -> np.ndarray:
    """Point curvature of a triangle surface.

    ``method="quadric"`` (default): ``mean`` = (κ_max + κ_min)/2 and ``min``/``max`` =
    principal curvatures from a weighted least-squares fit, at every vertex, of the
    height over its tangent plane by h = a x² + b xy + c y² + d x + e y, the
    neighbours weighted by a ``radius``-step random walk on the vertex graph (the
    ``radius``-ring, weights falling off with the ring; ``radius`` ≈ the
    neighbourhood's radius in average edge lengths: larger = smoother), the
    curvatures being those of the fitted graph at the vertex (its slope included).
    Vectorised numpy (sparse products of a moment matrix, no neighbour lists).
    ``method="libigl"``: libigl's ``principal_curvature`` (unweighted quadric fit over
    the ``radius``-ring; ~5× slower, kept for comparison).  For both, ``gaussian`` =
    the angle defect divided by the mixed Voronoi area (libigl), with κ_max κ_min on
    boundary vertices where the angle defect is not a curvature, and vertices where
    the fit is singular (too few or degenerate neighbours) are filled from their
    neighbours.  Signs follow the triangles' orientation: positive where the surface
    bends away from its normal (a sphere with outward normals has mean curvature
    +1/R).  Units: 1/length (gaussian: 1/length²).  ``method="discrete"``: the
    one-ring operators of Meyer et al. (cotangent mean-curvature normal, angle
    defect; κ = H ± √(H² − K)) — noisier on irregular meshes; boundary vertices are
    filled from their neighbours.
    """
    if kind not in CURVATURE_KINDS:
        raise InputError(f"unknown curvature kind {kind!r}", hint="one of " + ", ".join(CURVATURE_KINDS))
    if radius < 1:
        raise InputError(f"curvature radius {radius} must be >= 1 (in average edge lengths)")
    if method not in CURVATURE_METHODS:
        raise InputError(f"unknown curvature method {method!r}", hint=", ".join(CURVATURE_METHODS))
    V = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    n = len(V)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    fit_ok = None
    def fit():
        """(κ_max, κ_min, fit ok) of the chosen fitting method."""
        if method == "libigl":
            import igl

            _pd1, _pd2, kmax, kmin, bad = igl.principal_curvature(V, F, int(radius), True)
            ok = np.ones(n, bool)
            ok[np.asarray(bad, np.int64)] = False
            return np.asarray(kmax, np.float64), np.asarray(kmin, np.float64), ok
        return _quadric_curvatures(V, F, int(radius))

    if method == "discrete":
        kmax, kmin, gauss = _discrete_curvatures(V, F)
    elif kind != "gaussian":
        kmax, kmin, fit_ok = fit()
    if kind == "gaussian" and method == "discrete":
        val = gauss
    elif kind == "gaussian":
        from . import topology

        val, _area = _angle_defect_curvature(V, F)
        bnd = np.zeros(n, bool)
        bnd[topology.edge_info(F).boundary.ravel()] = True
        fit_ok = np.ones(n, bool)
        if bnd.any():                      # the angle defect is no curvature there: the fit's κ_max κ_min
            kmax, kmin, ok = fit()
            val[bnd] = (kmax * kmin)[bnd]
            fit_ok = ok | ~bnd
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
    if fit_ok is not None:
        valid &= fit_ok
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


def _distance_jobs(P: np.ndarray, F: np.ndarray, jobs) -> list[np.ndarray]:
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
    workers = process_workers() if total >= THICKNESS_PARALLEL_MIN else 1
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
    from .topology import sort_with_order

    return sort_with_order(code.astype(np.int64))[1]   # 30-bit codes: packed value sort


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
            sol = dirichlet_solve(P, F[~in_t_tri], fixed, tau[fixed], "thickness extension")[:, 0]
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
    """Unit angle-weighted vertex normals; 0 on unreferenced vertices (numpy: equal to
    libigl's ``per_vertex_normals`` to 1e-15, without importing libigl)."""
    from . import topology

    return topology.vertex_normals(points, triangles, "angle")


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

def dirichlet_solve(points: np.ndarray, triangles: np.ndarray, fixed_ids: np.ndarray, fixed_values: np.ndarray,
                    what: str = "Laplace–Beltrami solve", robust: bool = True) -> np.ndarray:
    """Δφ = 0 on the triangles given, φ fixed on ``fixed_ids``, natural (homogeneous
    Neumann) conditions on every other boundary; returns (n, d).  The shared
    Laplace–Beltrami kernel (``cardiomesh_cli.laplace``): one factorisation, all
    components.  A connected piece of the domain with no fixed point has no
    solution: a MeshError naming ``what``."""
    from .laplace import LaplaceBeltrami

    vals = np.asarray(fixed_values, np.float64).reshape(len(fixed_ids), -1)
    lb = LaplaceBeltrami(points, triangles, robust=robust)
    out = lb.solve(fixed_ids, vals)
    if len(lb.unconstrained):   # the solver leaves such a piece 0; it is undefined
        bad = lb.unconstrained
        raise MeshError(f"{what}: a part of the domain ({bad.size} points, e.g. point {int(bad[0])}) "
                        "touches no region with known values or Dirichlet ring: the solution is undefined there",
                        hint="add its tag to the known/zero tags or impose a ring value")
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
        fixed_ids = np.flatnonzero(is_fixed & domain)
        # the operator of Σ_* only (its triangles): natural (Neumann) conditions on its free rings
        sol = dirichlet_solve(P, F[tri_dom], fixed_ids, fixed_val[fixed_ids], "harmonic extension", robust)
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
    "CURVATURE_METHODS", "curvature", "thickness_from_distances", "surface_thickness", "ThicknessResult", "project_from_edges",
    "outward_check", "thickening_displacement", "thicken_points", "ThickeningResult",
    "RingCondition", "ExtensionResult", "harmonic_extend",
    "SizeTerm", "parse_size_term", "check_size_parameters", "size_from_array", "size_combine",
]
