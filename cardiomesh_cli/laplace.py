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
triangles, and builds the intrinsic-Delaunay cotangent matrix of what remains —
vectorised here (plain cotangents from the coordinates, intrinsic flips only of
the edges with a negative weight), which is also more accurate than libigl's
(measured against long-double cotangents of the planar Delaunay triangulation
of squashed flat patches: ≤ 5e-12 relative vs libigl's up to 6e-5: libigl
takes every cotangent from edge lengths, which loses digits on needles);
libigl remains the fallback (non-manifold edges, zero-area triangles).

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


_EPS = float(np.finfo(np.float64).eps)
#: flips per intrinsic-Delaunay round are independent (no triangle in two); more
#: rounds than this hand the mesh to libigl's sequential algorithm
IDT_MAX_ROUNDS = 100
#: a weight above −IDT_ROUNDING × eps × (sums of the cotangents of its two triangles)
#: is rounding (a cocircular quad: both diagonals give the same Laplacian), not flipped
IDT_ROUNDING = 16.0


def _sorted_unique(x: np.ndarray) -> np.ndarray:
    x = np.sort(x)
    return x[np.r_[True, x[1:] != x[:-1]]] if x.size else x


def _kahan_area(a, b, c):
    """Triangle areas from side lengths (Kahan's stable form of Heron's formula)."""
    s = np.sort(np.stack([a, b, c], 1), axis=1)
    c, b, a = s[:, 0], s[:, 1], s[:, 2]
    q = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))
    return 0.25 * np.sqrt(np.maximum(q, 0.0))


def _cots_from_lengths(L):
    """(k, 3) corner cotangents of triangles given by their (k, 3) opposite side lengths."""
    A4 = 4.0 * _kahan_area(L[:, 0], L[:, 1], L[:, 2])
    s = L * L
    return np.stack([s[:, 1] + s[:, 2] - s[:, 0], s[:, 2] + s[:, 0] - s[:, 1],
                     s[:, 0] + s[:, 1] - s[:, 2]], 1) / A4[:, None]


@np.errstate(divide="ignore", invalid="ignore")   # degenerate triangles: checked, then libigl
def _intrinsic_delaunay_edges(P: np.ndarray, T: np.ndarray):
    """Edges ``(i, j)`` (i < j) and weights ``w`` (½(cot α + cot β)) of the intrinsic
    Delaunay cotangent Laplacian of (P, T), or ``None`` where the vectorised
    algorithm does not apply (non-finite cotangents, non-manifold edges, a flip
    that would make a loop, too many rounds): the caller then uses libigl.

    The plain cotangent weights come first (vectorised, from the coordinates).
    Only interior edges with a negative weight (opposite angles summing to more
    than π) are flipped, intrinsically (edge lengths, the unfolded quad), in
    rounds of independent flips (no triangle in two flips of a round; the most
    negative first); a flip changes the weights of its quad's five edges only,
    so later rounds look at those.  A weight within rounding of 0 (a cocircular
    quad: both diagonals give the same Laplacian) is not flipped.  Returns
    ``(i, j, w, ordered)`` (``ordered``: sorted by (i, j), no repeats).  The intrinsic
    Delaunay Laplacian does not depend on the order of the flips, so the result
    is libigl's ``intrinsic_delaunay_cotmatrix`` up to rounding; on a mesh that
    is already Delaunay it is the plain cotangent matrix.
    """
    n, m = len(P), len(T)
    H = 3 * m
    G = P[T.T]                                              # (3 corners, m, 3)
    Ev = (G[2] - G[1], G[0] - G[2], G[1] - G[0])            # side opposite corner k
    cr = np.cross(Ev[1], Ev[2])
    D = np.sqrt(np.einsum("ij,ij->i", cr, cr))             # twice the area
    L2 = np.empty((m, 3))
    for k in range(3):
        L2[:, k] = np.einsum("ij,ij->i", Ev[k], Ev[k])
    del G, Ev, cr
    # cot of corner k = (l_{k+1}² + l_{k+2}² − l_k²) / (2 · twice the area)
    S = L2.sum(1) / (2.0 * D)                              # cot₀ + cot₁ + cot₂: the rounding scale of each
    C = L2.sum(1)[:, None] - 2.0 * L2
    C /= 2.0 * D[:, None]
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(S))):
        return None
    C = C.ravel()
    # half-edge h = 3t + k is the side (T[t, k+1], T[t, k+2]) opposite corner k of triangle t
    a = T[:, [1, 2, 0]].ravel()
    b = T[:, [2, 0, 1]].ravel()
    key = np.minimum(a, b)
    key *= n
    key += np.maximum(a, b)
    del a, b
    if float(n) * n * H < 2.0 ** 62:
        # one value sort of (edge key, half-edge) packed in an int64: ~10x faster than argsort
        key *= H
        key += np.arange(H)
        ks, hs = np.divmod(np.sort(key), H)
    else:  # pragma: no cover - meshes beyond ~1e7 vertices
        hs = np.argsort(key, kind="stable")
        ks = key[hs]
    del key
    first = np.empty(H, bool)
    first[0] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    cnt = np.diff(np.r_[starts, H])
    if cnt.max() > 2:
        return None                                         # a non-manifold edge
    Cs = C[hs]
    w = 0.5 * np.add.reduceat(Cs, starts)
    uk = ks[starts]
    lo, hi = np.divmod(uk, n)
    # not Delaunay: an interior edge whose weight is negative beyond rounding (the rounding
    # of a cotangent computed from the side lengths is ~eps × the triangle's sum of cotangents)
    neg = np.flatnonzero((w < 0) & (cnt == 2))
    if neg.size:
        s0, s1 = S[hs[starts[neg]] // 3], S[hs[starts[neg] + 1] // 3]
        neg = neg[w[neg] < -IDT_ROUNDING * _EPS * (s0 + s1)]
    if neg.size == 0:
        return lo, hi, w, True
    del Cs
    E = len(starts)
    he_edge = np.empty(H, np.int64)
    he_edge[hs] = np.cumsum(first) - 1
    slot = np.full((E, 2), -1, np.int64)                    # the edge's half-edges (-1: boundary)
    slot[:, 0] = hs[starts]
    two = cnt == 2
    slot[two, 1] = hs[starts[two] + 1]
    del ks, hs, first, starts, cnt, two
    ev = np.stack([lo, hi], 1)
    Lf = np.sqrt(L2, out=L2).ravel()

    def weights(ids):
        s0, s1 = slot[ids, 0], slot[ids, 1]
        inner = s1 >= 0
        s1 = np.where(inner, s1, s0)
        w = 0.5 * (C[s0] + np.where(inner, C[s1], 0.0))
        return w, inner & (w < -IDT_ROUNDING * _EPS * (S[s0 // 3] + S[s1 // 3]))

    cand = neg
    Tm = T.copy()
    for _ in range(IDT_MAX_ROUNDS):
        h1, h2 = slot[cand, 0], slot[cand, 1]
        t1, k1 = np.divmod(h1, 3)
        t2, k2 = np.divmod(h2, 3)
        if np.any(t1 == t2):
            return None
        rank = np.empty(len(cand), np.int64)
        rank[np.argsort(w[cand], kind="stable")] = np.arange(len(cand))
        best = np.full(m, len(cand), np.int64)
        np.minimum.at(best, t1, rank)
        np.minimum.at(best, t2, rank)
        sel = (best[t1] == rank) & (best[t2] == rank)
        e, h1, t1, k1, t2, k2 = (x[sel] for x in (cand, h1, t1, k1, t2, k2))
        #         v1                 v1
        #        /|\                / \
        #      v3 | v4    =>     v3 --- v4      t1 = (v4, v1, v2) -> (v4, v1, v3)
        #        \|/                \ /         t2 = (v3, .., ..) -> (v3, v2, v4)
        #         v2                 v2
        v4 = Tm[t1, k1]
        v1 = Tm[t1, (k1 + 1) % 3]
        v2 = Tm[t1, (k1 + 2) % 3]
        v3 = Tm[t2, k2]
        if np.any(v3 == v4):
            return None
        p, q = (k2 + 1) % 3, (k2 + 2) % 3
        v1_at_p = Tm[t2, p] == v1                           # t2's orientation need not match
        h14 = 3 * t1 + (k1 + 2) % 3                         # side v4-v1
        h24 = 3 * t1 + (k1 + 1) % 3                         # side v2-v4
        h13 = 3 * t2 + np.where(v1_at_p, q, p)              # side v3-v1 (opposite v2)
        h23 = 3 * t2 + np.where(v1_at_p, p, q)              # side v3-v2 (opposite v1)
        le, l14, l24, l13, l23 = Lf[h1], Lf[h14], Lf[h24], Lf[h13], Lf[h23]
        # unfold the quad: v1 = (0, 0), v2 = (le, 0), v4 above, v3 below
        x4 = (le * le + l14 * l14 - l24 * l24) / (2.0 * le)
        x3 = (le * le + l13 * l13 - l23 * l23) / (2.0 * le)
        y4 = 2.0 * _kahan_area(le, l14, l24) / le
        y3 = 2.0 * _kahan_area(le, l13, l23) / le
        f = np.hypot(x4 - x3, y4 + y3)
        e14, e24, e13, e23 = he_edge[h14], he_edge[h24], he_edge[h13], he_edge[h23]
        b1, b2 = 3 * t1, 3 * t2
        Tm[t1] = np.stack([v4, v1, v3], 1)
        Tm[t2] = np.stack([v3, v2, v4], 1)
        Q1 = np.stack([l13, f, l14], 1)
        Q2 = np.stack([l24, f, l23], 1)
        C1, C2 = _cots_from_lengths(Q1), _cots_from_lengths(Q2)
        S[t1], S[t2] = C1.sum(1), C2.sum(1)
        for k in range(3):
            Lf[b1 + k], Lf[b2 + k] = Q1[:, k], Q2[:, k]
            C[b1 + k], C[b2 + k] = C1[:, k], C2[:, k]
        he_edge[b1], he_edge[b1 + 1], he_edge[b1 + 2] = e13, e, e14
        he_edge[b2], he_edge[b2 + 1], he_edge[b2 + 2] = e24, e, e23
        for eo, hold, hnew in ((e13, h13, b1), (e14, h14, b1 + 2), (e24, h24, b2), (e23, h23, b2 + 2)):
            s = (slot[eo, 1] == hold).astype(np.int64)      # the slot that held the old half-edge
            slot[eo, s] = hnew
        slot[e, 0], slot[e, 1] = b1 + 1, b2 + 1             # the flipped edge keeps its id
        ev[e, 0], ev[e, 1] = np.minimum(v3, v4), np.maximum(v3, v4)
        aff = _sorted_unique(np.concatenate([e, e13, e14, e24, e23]))
        w[aff], bad = weights(aff)
        cand = _sorted_unique(np.concatenate([cand[~sel], aff[bad]]))
        cand = cand[weights(cand)[1]]
        if cand.size == 0:
            # a flip that made a degenerate triangle: let libigl decide
            return (ev[:, 0], ev[:, 1], w, False) if np.all(np.isfinite(w)) else None
    return None


def _edge_laplacian(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray, ordered: bool = False):
    """K (n×n CSR, sorted indices): K_ij = K_ji = −w, K_ii = Σ_j w_ij, from edges i < j
    (``ordered``: sorted by (i, j) without repeats; else sorted and repeats summed here)."""
    import scipy.sparse as sp

    if not ordered:
        key = i * n + j
        E = len(key)
        if float(n) * n * E < 2.0 ** 62:
            key, order = np.divmod(np.sort(key * E + np.arange(E)), E)   # packed value sort
        else:  # pragma: no cover - meshes beyond ~1e7 vertices
            order = np.argsort(key, kind="stable")
            key = key[order]
        first = np.r_[True, key[1:] != key[:-1]]
        starts = np.flatnonzero(first)
        w = np.add.reduceat(w[order], starts)               # repeated edges (intrinsic multi-edges)
        i, j = np.divmod(key[starts], n)
    diag = np.bincount(i, w, n) + np.bincount(j, w, n)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
    U = sp.csr_matrix((-w, j, indptr), shape=(n, n))      # strictly upper part, already in CSR order
    K = U + U.T.tocsr() + sp.diags_array(diag, format="csr")
    K = sp.csr_matrix(K)
    K.sort_indices()
    return K


def cotangent_laplacian(points, triangles, robust: bool = True):
    """Positive semi-definite stiffness matrix K (n×n, CSR): K = −cot Laplacian.

    With ``robust`` the matrix is the intrinsic-Delaunay cotangent matrix of the
    mesh with coincident vertices welded (rows/columns of welded vertices are
    folded onto their representative; the others are empty): computed by the
    vectorised flips of :func:`_intrinsic_delaunay_edges`, or where those do not
    apply by libigl, falling back to ``robust_laplacian`` if that still is not
    finite.  Returns ``(K, rep)`` with ``rep`` the representative vertex of each
    vertex.
    """
    import scipy.sparse as sp

    P = np.ascontiguousarray(points, np.float64)
    T = np.ascontiguousarray(triangles, np.int64).reshape(-1, 3)
    n = len(P)
    if not robust:
        import igl

        K = -igl.cotmatrix(P, T)
        return sp.csr_matrix(K), np.arange(n)
    from .topology import unique_sorted

    full_rep = np.arange(n)
    Tw = T
    if len(T):
        used = unique_sorted(T)
        rep = _weld(P[used])
        if np.any(rep != np.arange(len(used))):
            full_rep[used] = used[rep]
            Tw = full_rep[T]
    ok = (Tw[:, 0] != Tw[:, 1]) & (Tw[:, 1] != Tw[:, 2]) & (Tw[:, 0] != Tw[:, 2])
    if not ok.all():
        Tw = Tw[ok]
    Tw = np.ascontiguousarray(Tw)
    if len(Tw) == 0:
        return sp.csr_matrix((n, n)), full_rep
    edges = _intrinsic_delaunay_edges(P, Tw)
    if edges is not None:
        return _edge_laplacian(n, *edges), full_rep
    return _libigl_intrinsic_laplacian(P, Tw), full_rep


def _libigl_intrinsic_laplacian(P, Tw):
    """libigl's intrinsic-Delaunay cotangent matrix (``robust_laplacian`` if not finite)."""
    import igl
    import scipy.sparse as sp

    from .topology import unique_sorted

    n = len(P)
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
    return sp.csr_matrix((Kc.data, (used[Kc.row], used[Kc.col])), shape=(n, n))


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
        Ku = K[u_ids]              # CSR throughout (the AMG path wants CSR; Cholesky converts)
        Kuu, Kuk = Ku[:, u_ids], Ku[:, k_ids]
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


#: unknowns per column from which a first solve uses AMG-preconditioned CG instead
#: of the Cholesky factorisation (k columns: from k × this many unknowns).  Measured
#: (cap sphere of ``benchmarks/bench_size.py``, one solve; Cholesky vs Ruge–Stüben
#: setup + CG): 1 column 0.070 vs 0.084 s at 25k unknowns, 0.20 vs 0.18 s at 49k,
#: 0.37 vs 0.30 s at 74k, 0.98 vs 0.48 s at 124k; 3 columns 0.39 vs 0.76 s at 74k,
#: 1.03 vs 0.99 s at 124k; at 249k (1M triangles) Cholesky 3.4 s, AMG 0.5 s + 0.8 s
#: per column.
AMG_MIN_UNKNOWNS = 45_000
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
    columns; then — or straight away if the first call has more columns, or fewer
    than ``AMG_MIN_UNKNOWNS`` unknowns per column, or if CG does not converge — the
    Cholesky factorisation from ``fallback()``."""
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
        if (state["direct"] is not None or state["cols"] + b.shape[1] > AMG_MAX_COLUMNS
                or (state["M"] is None and n < AMG_MIN_UNKNOWNS * b.shape[1])):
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
    """Solver function for the SPD matrix A: AMG + CG from ``AMG_MIN_UNKNOWNS``
    unknowns per column (while few columns are solved), sparse Cholesky otherwise."""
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
