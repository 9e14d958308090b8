"""Laplace–Beltrami solves on triangle surfaces (harmonic maps and extensions).

Δφ = 0 on the domain, φ = given values on Dirichlet vertices, homogeneous
Neumann (the natural condition of the P1 finite-element weak form) on every
other boundary.  The stiffness matrix is the cotangent Laplacian.

Robustness (measured, see ``tests/test_laplace.py``):

* the plain cotangent matrix (``igl.cotmatrix``) gives NaN/inf entries on
  collapsed triangles (two coincident vertices) and negative weights on obtuse
  ones (no maximum principle: a harmonic extension can overshoot its data);
* ``igl.intrinsic_delaunay_cotmatrix`` has non-negative weights and keeps the
  linear precision of the cotangent matrix on flat patches, but aborts
  (``std::bad_alloc``) on zero-length edges;
* ``robust_laplacian.mesh_laplacian`` never fails but its tufted cover does not
  reproduce linear functions on open patches (errors of 40 % of the data range
  near sliver boundaries), so it is only the last resort.

The robust default therefore welds coincident vertices (a collapsed triangle
has zero area and contributes nothing to the P1 stiffness), drops the collapsed
triangles, and builds the intrinsic-Delaunay cotangent matrix of what remains.
One sparse Cholesky factorisation is computed per (Dirichlet set, region) and
reused for every right-hand side and every component of a vector field.
"""

from __future__ import annotations

import hashlib

import numpy as np


def _key(*arrays) -> str:
    h = hashlib.sha1()
    for a in arrays:
        if a is None:
            h.update(b"none")
        else:
            a = np.ascontiguousarray(a)
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()


def _weld(points: np.ndarray, rel_tol: float = 1e-12) -> np.ndarray:
    """Representative id (the smallest) per point: points closer than
    rel_tol × diagonal share one."""
    from .validate import coincident_vertex_groups

    n = len(points)
    if n == 0:
        return np.zeros(0, np.int64)
    lab = coincident_vertex_groups(points, rel_tol)
    rep = np.full(int(lab.max()) + 1, n, np.int64)
    np.minimum.at(rep, lab, np.arange(n))
    return rep[lab]


def cotangent_laplacian(points, triangles, robust: bool = True):
    """Positive semi-definite stiffness matrix K (n×n, CSR): K = −cot Laplacian.

    With ``robust`` the matrix is the intrinsic-Delaunay cotangent matrix of the
    mesh with coincident vertices welded (rows/columns of welded vertices are
    folded onto their representative; the others are empty), falling back to
    ``robust_laplacian`` if that still is not finite.  Returns ``(K, rep)`` with
    ``rep`` the representative vertex of each vertex.
    """
    import igl
    import scipy.sparse as sp

    P = np.ascontiguousarray(points, np.float64)
    T = np.ascontiguousarray(triangles, np.int64).reshape(-1, 3)
    n = len(P)
    if not robust:
        K = -igl.cotmatrix(P, T)
        return sp.csr_matrix(K), np.arange(n)
    from .topology import unique_sorted

    rep = _weld(P[unique_sorted(T)] if len(T) else P[:0])
    full_rep = np.arange(n)
    if len(T):
        used = unique_sorted(T)
        full_rep[used] = used[rep]
    Tw = full_rep[T]
    ok = (Tw[:, 0] != Tw[:, 1]) & (Tw[:, 1] != Tw[:, 2]) & (Tw[:, 0] != Tw[:, 2])
    Tw = np.ascontiguousarray(Tw[ok])
    K = None
    if len(Tw):
        # intrinsic Delaunay needs a manifold input; compact to the used vertices
        used = unique_sorted(Tw)
        remap = np.full(n, -1, np.int64)
        remap[used] = np.arange(len(used))
        Pc = np.ascontiguousarray(P[used])
        Tc = np.ascontiguousarray(remap[Tw])
        try:
            Kc = -igl.intrinsic_delaunay_cotmatrix(Pc, Tc)[0]
            if not np.all(np.isfinite(Kc.data)):
                Kc = None
        except (MemoryError, RuntimeError, ValueError):
            Kc = None
        if Kc is None:
            import robust_laplacian

            Kc = robust_laplacian.mesh_laplacian(Pc, Tc)[0]
        Kc = sp.coo_matrix(Kc)
        K = sp.csr_matrix((Kc.data, (used[Kc.row], used[Kc.col])), shape=(n, n))
    else:
        K = sp.csr_matrix((n, n))
    return K, full_rep


class LaplaceBeltrami:
    """Cotangent Laplace–Beltrami operator of a triangle surface, with cached
    Dirichlet factorisations.

    ``solve(fixed_ids, fixed_values, region=None)`` returns φ (n,) or (n, d) with
    Δφ = 0 on the free vertices of the domain, φ = ``fixed_values`` on
    ``fixed_ids`` and homogeneous Neumann on every other boundary.  ``region``
    (boolean per vertex) restricts the domain to the triangles whose three
    vertices are in it; vertices outside keep 0 unless fixed.  A free vertex in
    a domain component that has no Dirichlet vertex is undetermined and keeps 0
    (listed in ``unconstrained`` after the solve).
    """

    def __init__(self, points, triangles, robust: bool = True):
        self.points = np.ascontiguousarray(points, np.float64)
        self.triangles = np.ascontiguousarray(triangles, np.int64).reshape(-1, 3)
        self.robust = robust
        self.n = len(self.points)
        self._K: dict[str, tuple] = {}
        self._fact: dict[str, tuple] = {}
        self.unconstrained = np.zeros(0, np.int64)

    # -- operators -------------------------------------------------------
    def _region_tris(self, region) -> np.ndarray:
        if region is None:
            return self.triangles
        region = np.asarray(region, bool).reshape(-1)
        if region.shape[0] != self.n:
            raise ValueError(f"region has {region.shape[0]} values for {self.n} points")
        return self.triangles[region[self.triangles].all(1)]

    def stiffness(self, region=None):
        """(K, rep, domain triangles) for the region (cached)."""
        key = _key(None if region is None else np.asarray(region, bool))
        if key not in self._K:
            tris = self._region_tris(region)
            K, rep = cotangent_laplacian(self.points, tris, self.robust)
            self._K[key] = (K, rep, tris)
        return self._K[key]

    def _factor(self, fixed_ids: np.ndarray, region):
        import scipy.sparse as sp
        rkey = None if region is None else np.asarray(region, bool)
        key = _key(fixed_ids, rkey)
        if key in self._fact:
            return self._fact[key]
        K, rep, tris = self.stiffness(region)
        n = self.n
        in_domain = np.zeros(n, bool)
        in_domain[rep[tris].ravel()] = True
        fixed_rep = np.zeros(n, bool)
        fixed_rep[rep[fixed_ids]] = True
        # components of the domain graph; those with no Dirichlet vertex are undetermined
        # (through the domain triangles: explicit zero weights must not split a component)
        from .topology import vertex_components

        ncomp, lab = vertex_components(n, rep[tris])
        has_fixed = np.zeros(ncomp, bool)
        has_fixed[lab[fixed_rep]] = True
        unknown = in_domain & ~fixed_rep & has_fixed[lab]
        unconstrained = np.flatnonzero(in_domain & ~fixed_rep & ~has_fixed[lab])
        u_ids = np.flatnonzero(unknown)
        k_ids = np.flatnonzero(fixed_rep)
        Kuu = sp.csc_matrix(K[u_ids][:, u_ids])
        Kuk = sp.csr_matrix(K[u_ids][:, k_ids])
        solver = None
        if len(u_ids):
            solver = _spd_solver(Kuu)
        out = (u_ids, k_ids, Kuk, solver, rep, unconstrained)
        self._fact[key] = out
        return out

    # -- solves ----------------------------------------------------------
    def solve(self, fixed_ids, fixed_values, region=None) -> np.ndarray:
        fixed_ids = np.asarray(fixed_ids, np.int64).reshape(-1)
        vals = np.asarray(fixed_values, np.float64)
        scalar = vals.ndim == 1
        vals = vals.reshape(len(fixed_ids), -1)
        if len(fixed_ids) == 0:
            raise ValueError("a Dirichlet condition on at least one vertex is needed")
        if not np.all(np.isfinite(vals)):
            raise ValueError("Dirichlet values are not finite")
        order = np.argsort(fixed_ids, kind="stable")
        fixed_ids, vals = fixed_ids[order], vals[order]
        u_ids, k_ids, Kuk, solver, rep, unconstrained = self._factor(_unique(fixed_ids), region)
        d = vals.shape[1]
        # Dirichlet value at each representative: the value given (last wins on repeats)
        y = np.zeros((self.n, d))
        y[rep[fixed_ids]] = vals
        phi = np.zeros((self.n, d))
        if solver is not None:
            rhs = -(Kuk @ y[k_ids])
            phi[u_ids] = solver(rhs)
        phi[k_ids] = y[k_ids]
        phi = phi[rep]            # welded vertices take their representative's value
        phi[fixed_ids] = vals     # the Dirichlet values exactly as given
        self.unconstrained = unconstrained
        if not np.all(np.isfinite(phi)):
            raise FloatingPointError("Laplace–Beltrami solve produced non-finite values")
        return phi[:, 0] if scalar else phi


def _unique(x):
    from .topology import unique_sorted

    return unique_sorted(np.asarray(x, np.int64))


#: unknowns from which a solve starts with AMG-preconditioned CG instead of the
#: Cholesky factorisation.  Measured (cap sphere of ``benchmarks/bench_size.py``,
#: 1M triangles, 249k unknowns): Cholesky 3.4 s, Ruge–Stüben setup 0.5 s + 0.8 s
#: per column; at 25k unknowns both ~0.1 s.
AMG_MIN_UNKNOWNS = 120_000
#: columns solved by CG before the factorisation pays off (each CG column costs
#: about 25 % of a factorisation at 249k unknowns: a 3-component field 3.6-3.8 s
#: by CG vs 3.8-4.8 s by Cholesky, 1M triangles); later columns use Cholesky.
AMG_MAX_COLUMNS = 3
#: relative residual of the CG solves: the solution then matches the direct one
#: to ~4e-10 relative (measured at 249k unknowns)
AMG_RTOL = 1e-10


def _pcg(A, b, M, rtol: float, maxiter: int):
    """Preconditioned CG for one column; returns (x, converged).

    Inner products by einsum (not BLAS ``dot``): a threaded BLAS on a loaded
    machine made each dot of a 25k vector cost milliseconds.
    """
    def dot(u, v):
        return float(np.einsum("i,i->", u, v))

    x = np.zeros_like(b)
    r = b.copy()
    bn = np.sqrt(dot(b, b))
    if bn == 0.0:
        return x, True
    z = M(r)
    p = z.copy()
    rz = dot(r, z)
    for _ in range(maxiter):
        Ap = A @ p
        alpha = rz / dot(p, Ap)
        x += alpha * p
        r -= alpha * Ap
        if np.sqrt(dot(r, r)) <= rtol * bn:
            return x, True
        z = M(r)
        rz, rz_old = dot(r, z), rz
        p *= rz / rz_old
        p += z
    return x, False


def _amg_preconditioner(Ar):
    """One symmetric V-cycle of a Ruge–Stüben hierarchy of Ar, or ``None`` if the setup fails."""
    import pyamg

    try:
        # forward Gauss–Seidel before, backward after: a symmetric V-cycle at half the
        # sweeps of the default symmetric smoother (1M triangles: 0.77 s vs 1.04 s per column)
        ml = pyamg.ruge_stuben_solver(Ar, presmoother=("gauss_seidel", {"sweep": "forward"}),
                                      postsmoother=("gauss_seidel", {"sweep": "backward"}))
    except Exception:  # pragma: no cover - fall back to the direct solve
        return None
    levels = ml.levels

    def M(b, i=0):
        # one V-cycle (pyamg's aspreconditioner also computes residual norms
        # by BLAS dots it does not need)
        L = levels[i]
        if i == len(levels) - 1:
            return ml.coarse_solver(L.A, b)
        x = np.zeros_like(b)
        L.presmoother(L.A, x, b)
        e = M(L.R @ (b - L.A @ x), i + 1)
        x += L.P @ e
        L.postsmoother(L.A, x, b)
        return x

    return M


def _amg_solver(A, fallback):
    """Solver function: CG preconditioned by a Ruge–Stüben AMG hierarchy (built at
    the first solve, reused for every column) for the first ``AMG_MAX_COLUMNS``
    columns; then — or straight away if the first call has more columns, or if CG
    does not converge — the Cholesky factorisation from ``fallback()``."""
    import scipy.sparse as sp

    Ar = sp.csr_matrix(A)
    state = {"cols": 0, "direct": None, "M": None}
    n = Ar.shape[0]

    def direct():
        if state["direct"] is None:
            state["direct"] = fallback()
        return state["direct"]

    def solve(b):
        b = np.ascontiguousarray(b, np.float64).reshape(n, -1)
        if state["direct"] is not None or state["cols"] + b.shape[1] > AMG_MAX_COLUMNS:
            return direct()(b)
        if state["M"] is None:
            state["M"] = _amg_preconditioner(Ar)
            if state["M"] is None:  # pragma: no cover
                return direct()(b)
        state["cols"] += b.shape[1]
        out = np.empty_like(b)
        for j in range(b.shape[1]):
            xj, ok = _pcg(Ar, np.ascontiguousarray(b[:, j]), state["M"], AMG_RTOL, 500)
            if not ok:
                return direct()(b)
            out[:, j] = xj
        return out

    return solve


def _spd_solver(A):
    """Solver function for the SPD matrix A: AMG + CG above ``AMG_MIN_UNKNOWNS``
    (while few columns are solved), sparse Cholesky otherwise."""
    if A.shape[0] >= AMG_MIN_UNKNOWNS:
        try:
            import pyamg  # noqa: F401
        except ImportError:  # pragma: no cover - pyamg is a dependency
            return _cholesky(A)
        return _amg_solver(A, lambda: _cholesky(A))
    return _cholesky(A)


def _cholesky(A):
    """A solver function for the SPD matrix A (sparse Cholesky, factor once)."""
    import igl
    import scipy.sparse as sp

    A = sp.csc_matrix(A)
    data = igl.min_quad_with_fixed_data()
    n = A.shape[0]
    ok = igl.min_quad_with_fixed_precompute(A, np.zeros(0, np.int64), sp.csc_matrix((0, n)), True, data)
    if ok is False:  # pragma: no cover - igl reports failure by return value
        from scipy.sparse.linalg import splu

        lu = splu(A)
        return lambda b: lu.solve(np.ascontiguousarray(b))

    def solve(b):
        # min 0.5 z'Az + z'B  <=>  A z = -B
        b = np.ascontiguousarray(b, np.float64).reshape(n, -1)
        return igl.min_quad_with_fixed_solve(data, -b, np.zeros((0, b.shape[1])), np.zeros((0, b.shape[1])))

    return solve


def harmonic_extension(points, triangles, fixed_ids, fixed_values, region=None, robust: bool = True) -> np.ndarray:
    """One-off harmonic extension of ``fixed_values`` from ``fixed_ids``."""
    return LaplaceBeltrami(points, triangles, robust).solve(fixed_ids, fixed_values, region)


__all__ = ["LaplaceBeltrami", "harmonic_extension", "cotangent_laplacian"]
