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

The Dirichlet elimination is assembled straight from the weighted edge list
(K_uu's lower triangle and diagonal, the coupling K_uk), never forming K.  One
sparse Cholesky factorisation (CHOLMOD, supernodal, through cvxopt; libigl's
simplicial Cholesky as the fallback) is computed per (Dirichlet set, region) and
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
    from ..validate import coincident_vertex_groups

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

    Layout: half-edge ``h = k·m + t`` (corner-major) is the side (T[t, k+1],
    T[t, k+2]) opposite corner k of triangle t, so per-corner quantities are
    contiguous rows and every gather is a 1-D ``np.take`` (fancy indexing of
    (m, 3) arrays and row sums cost 4–10× more at 50k triangles).
    """
    n, m = len(P), len(T)
    H = 3 * m
    Tc = np.ascontiguousarray(T.T)                          # Tc[k, t] = T[t, k]
    X = np.take(np.ascontiguousarray(P.T), Tc, axis=1)      # (coordinate, corner, triangle)
    Ev = [X[:, (k + 2) % 3] - X[:, (k + 1) % 3] for k in range(3)]   # side opposite corner k
    e1, e2 = Ev[1], Ev[2]
    cx = e1[1] * e2[2] - e1[2] * e2[1]
    cy = e1[2] * e2[0] - e1[0] * e2[2]
    cz = e1[0] * e2[1] - e1[1] * e2[0]
    D2 = 2.0 * np.sqrt(cx * cx + cy * cy + cz * cz)         # 2 × twice the area
    L2 = np.empty((3, m))
    for k in range(3):
        e = Ev[k]
        L2[k] = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    del X, Ev, e1, e2, cx, cy, cz
    # cot of corner k = (l_{k+1}² + l_{k+2}² − l_k²) / (2 · twice the area)
    tot = L2[0] + L2[1] + L2[2]
    S = tot / D2                                            # cot₀ + cot₁ + cot₂: the rounding scale of each
    C = (tot - 2.0 * L2) / D2
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(S))):
        return None
    C = C.ravel()
    a = np.roll(Tc, -1, axis=0).ravel()                     # T[t, k+1] at h = k·m + t
    b = np.roll(Tc, -2, axis=0).ravel()                     # T[t, k+2]
    key = np.minimum(a, b)
    key *= n
    key += np.maximum(a, b)
    del a, b
    from .topology import sort_with_order

    ks, hs = sort_with_order(key)                          # (edge key, half-edge) order
    del key
    first = np.empty(H, bool)
    first[0] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    cnt = np.diff(np.r_[starts, H])
    if cnt.max() > 2:
        return None                                         # a non-manifold edge
    Cs = np.take(C, hs)
    w = 0.5 * np.add.reduceat(Cs, starts)
    uk = np.take(ks, starts)
    lo, hi = np.divmod(uk, n)
    # not Delaunay: an interior edge whose weight is negative beyond rounding (the rounding
    # of a cotangent computed from the side lengths is ~eps × the triangle's sum of cotangents)
    neg = np.flatnonzero((w < 0) & (cnt == 2))
    if neg.size:
        s0, s1 = S[hs[starts[neg]] % m], S[hs[starts[neg] + 1] % m]
        neg = neg[w[neg] < -IDT_ROUNDING * _EPS * (s0 + s1)]
    if neg.size == 0:
        return lo, hi, w, True
    del Cs
    E = len(starts)
    he_edge = np.empty(H, np.int64)
    he_edge[hs] = np.cumsum(first) - 1
    slot0 = np.take(hs, starts)                             # the edge's half-edges (slot1 −1: boundary)
    slot1 = np.full(E, -1, np.int64)
    two = cnt == 2
    slot1[two] = hs[starts[two] + 1]
    del ks, hs, first, starts, cnt, two
    ev0, ev1 = lo.copy(), hi.copy()
    Lf = np.sqrt(L2, out=L2).ravel()
    Tf = Tc.ravel().copy()                                  # corner vertex at h: Tf[k·m + t] = T[t, k]

    def weights(ids):
        s0, s1 = slot0[ids], slot1[ids]
        inner = s1 >= 0
        s1 = np.where(inner, s1, s0)
        w = 0.5 * (C[s0] + np.where(inner, C[s1], 0.0))
        return w, inner & (w < -IDT_ROUNDING * _EPS * (S[s0 % m] + S[s1 % m]))

    cand = neg
    for _ in range(IDT_MAX_ROUNDS):
        h1, h2 = slot0[cand], slot1[cand]
        k1, t1 = np.divmod(h1, m)
        k2, t2 = np.divmod(h2, m)
        if np.any(t1 == t2):
            return None
        rank = np.empty(len(cand), np.int64)
        rank[np.argsort(w[cand], kind="stable")] = np.arange(len(cand))
        best = np.full(m, len(cand), np.int64)
        np.minimum.at(best, t1, rank)
        np.minimum.at(best, t2, rank)
        sel = (best[t1] == rank) & (best[t2] == rank)
        e, h1, t1, k1, h2, t2, k2 = (x[sel] for x in (cand, h1, t1, k1, h2, t2, k2))
        #         v1                 v1
        #        /|\                / \
        #      v3 | v4    =>     v3 --- v4      t1 = (v4, v1, v2) -> (v4, v1, v3)
        #        \|/                \ /         t2 = (v3, .., ..) -> (v3, v2, v4)
        #         v2                 v2
        c1, c2 = (k1 + 1) % 3 * m + t1, (k1 + 2) % 3 * m + t1   # t1's corners after k1
        v4, v1, v2 = Tf[h1], Tf[c1], Tf[c2]
        v3 = Tf[h2]
        if np.any(v3 == v4):
            return None
        p, q = (k2 + 1) % 3 * m + t2, (k2 + 2) % 3 * m + t2     # t2's corners after k2
        v1_at_p = Tf[p] == v1                               # t2's orientation need not match
        h14, h24 = c2, c1                                   # sides v4-v1 (opposite v2), v2-v4 (opposite v1)
        h13 = np.where(v1_at_p, q, p)                       # side v3-v1 (opposite v2)
        h23 = np.where(v1_at_p, p, q)                       # side v3-v2 (opposite v1)
        le, l14, l24, l13, l23 = Lf[h1], Lf[h14], Lf[h24], Lf[h13], Lf[h23]
        # unfold the quad: v1 = (0, 0), v2 = (le, 0), v4 above, v3 below
        x4 = (le * le + l14 * l14 - l24 * l24) / (2.0 * le)
        x3 = (le * le + l13 * l13 - l23 * l23) / (2.0 * le)
        y4 = 2.0 * _kahan_area(le, l14, l24) / le
        y3 = 2.0 * _kahan_area(le, l13, l23) / le
        f = np.hypot(x4 - x3, y4 + y3)
        e14, e24, e13, e23 = he_edge[h14], he_edge[h24], he_edge[h13], he_edge[h23]
        # the new triangles t1 = (v4, v1, v3), t2 = (v3, v2, v4): corner k at k·m + t
        n1 = (t1, m + t1, 2 * m + t1)
        n2 = (t2, m + t2, 2 * m + t2)
        for k, (a1, a2) in enumerate(((v4, v3), (v1, v2), (v3, v4))):
            Tf[n1[k]], Tf[n2[k]] = a1, a2
        Q1 = np.stack([l13, f, l14], 1)
        Q2 = np.stack([l24, f, l23], 1)
        C1, C2 = _cots_from_lengths(Q1), _cots_from_lengths(Q2)
        S[t1], S[t2] = C1.sum(1), C2.sum(1)
        for k in range(3):
            Lf[n1[k]], Lf[n2[k]] = Q1[:, k], Q2[:, k]
            C[n1[k]], C[n2[k]] = C1[:, k], C2[:, k]
        he_edge[n1[0]], he_edge[n1[1]], he_edge[n1[2]] = e13, e, e14
        he_edge[n2[0]], he_edge[n2[1]], he_edge[n2[2]] = e24, e, e23
        for eo, hold, hnew in ((e13, h13, n1[0]), (e14, h14, n1[2]), (e24, h24, n2[0]), (e23, h23, n2[2])):
            in1 = slot1[eo] == hold                         # the slot that held the old half-edge
            slot1[eo[in1]] = hnew[in1]
            slot0[eo[~in1]] = hnew[~in1]
        slot0[e], slot1[e] = n1[1], n2[1]                   # the flipped edge keeps its id
        ev0[e], ev1[e] = np.minimum(v3, v4), np.maximum(v3, v4)
        aff = _unique(np.concatenate([e, e13, e14, e24, e23]))
        w[aff], bad = weights(aff)
        cand = _unique(np.concatenate([cand[~sel], aff[bad]]))
        cand = cand[weights(cand)[1]]
        if cand.size == 0:
            # a flip that made a degenerate triangle: let libigl decide
            return (ev0, ev1, w, False) if np.all(np.isfinite(w)) else None
    return None


def _edge_laplacian(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray, ordered: bool = False):
    """K (n×n CSR, sorted indices): K_ij = K_ji = −w, K_ii = Σ_j w_ij, from edges i < j
    (``ordered``: sorted by (i, j) without repeats; else sorted and repeats summed here)."""
    import scipy.sparse as sp

    if not ordered:
        from .topology import sort_with_order

        key, order = sort_with_order(i * n + j)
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


def stiffness_edges(points, triangles, robust: bool = True):
    """The stiffness matrix K = −(cotangent Laplacian) as weighted edges:
    ``(i, j, w, ordered, rep)`` with K = Σ w (e_i − e_j)(e_i − e_j)ᵀ over the edges
    i < j (``ordered``: sorted by (i, j) without repeats; otherwise repeats, the
    multi-edges of an intrinsic triangulation, are summed), and ``rep`` the
    representative vertex of each vertex.

    With ``robust`` the weights are those of the intrinsic-Delaunay cotangent
    matrix of the mesh with coincident vertices welded (edges join representatives;
    welded vertices have none): computed by the vectorised flips of
    :func:`_intrinsic_delaunay_edges`, or where those do not apply by libigl,
    falling back to ``robust_laplacian`` if that still is not finite.
    """
    P = np.ascontiguousarray(points, np.float64)
    T = np.ascontiguousarray(triangles, np.int64).reshape(-1, 3)
    n = len(P)
    if not robust:
        import igl

        return (*_upper_edges(-igl.cotmatrix(P, T)), np.arange(n))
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
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0), True, full_rep
    edges = _intrinsic_delaunay_edges(P, Tw)
    if edges is not None:
        return (*edges, full_rep)
    return (*_upper_edges(_libigl_intrinsic_laplacian(P, Tw)), full_rep)


def _upper_edges(K):
    """(i, j, w, ordered) of the symmetric stiffness matrix K: w = −K_ij, i < j."""
    import scipy.sparse as sp

    U = sp.triu(sp.csr_matrix(K), 1).tocsr()
    U.sum_duplicates()
    i = np.repeat(np.arange(U.shape[0]), np.diff(U.indptr))
    return i, U.indices.astype(np.int64), -U.data, True


def cotangent_laplacian(points, triangles, robust: bool = True):
    """Positive semi-definite stiffness matrix K (n×n, CSR): K = −cot Laplacian,
    from :func:`stiffness_edges`.  Returns ``(K, rep)``."""
    i, j, w, ordered, rep = stiffness_edges(points, triangles, robust)
    return _edge_laplacian(len(rep), i, j, w, ordered), rep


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
        self._E: dict[str, tuple] = {}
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

    def _edges(self, region):
        """(i, j, w, ordered, rep, domain triangles) for the region (cached)."""
        key = _key(None if region is None else np.asarray(region, bool))
        if key not in self._E:
            tris = self._region_tris(region)
            self._E[key] = (*stiffness_edges(self.points, tris, self.robust), tris)
        return self._E[key]

    def _factor(self, fixed_ids: np.ndarray, region):
        rkey = None if region is None else np.asarray(region, bool)
        key = _key(fixed_ids, rkey)
        if key in self._fact:
            return self._fact[key]
        i, j, w, _, rep, tris = self._edges(region)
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
        # the Dirichlet elimination straight from the edges: K_uu (its strictly lower
        # triangle and its diagonal) and the coupling K_uk, without forming K
        nu = len(u_ids)
        uidx = np.full(n, -1, np.int64)
        uidx[u_ids] = np.arange(nu)
        ui, uj = uidx[i], uidx[j]
        iu, ju = ui >= 0, uj >= 0
        diag = np.bincount(ui[iu], w[iu], nu) + np.bincount(uj[ju], w[ju], nu)
        both = iu & ju
        a, b = ui[both], uj[both]
        lower = (np.maximum(a, b), np.minimum(a, b), -w[both])
        to_i = iu & fixed_rep[j]                  # unknown i, Dirichlet j
        to_j = ju & fixed_rep[i]
        coupling = (np.concatenate([ui[to_i], uj[to_j]]), np.concatenate([j[to_i], i[to_j]]),
                    np.concatenate([w[to_i], w[to_j]]))
        solver = _cholesky(nu, *lower, diag) if nu else None
        out = (u_ids, k_ids, coupling, solver, rep, unconstrained)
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
        u_ids, k_ids, (rows, cols, w), solver, rep, unconstrained = self._factor(_unique(fixed_ids), region)
        d = vals.shape[1]
        # Dirichlet value at each representative: the value given (last wins on repeats)
        y = np.zeros((self.n, d))
        y[rep[fixed_ids]] = vals
        phi = np.zeros((self.n, d))
        if solver is not None:
            # K_uu φ_u = −K_uk y_k, and −K_uk = the coupling weights
            rhs = np.empty((len(u_ids), d))
            for c in range(d):
                rhs[:, c] = np.bincount(rows, w * y[cols, c], len(u_ids))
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


#: unknowns from which :func:`_cholesky` orders by geometric nested dissection when
#: given coordinates (below, CHOLMOD's AMD is as fast: the ordering is not worth it)
ND_MIN_UNKNOWNS = 20000


def _cholesky(n: int, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, diag: np.ndarray,
              points: np.ndarray | None = None, perm: np.ndarray | None = None):
    """A solver function ``b (n, d) -> x`` for the SPD matrix A given by its strictly
    lower triangle (triplets, repeats summed) and its diagonal: factored once.

    ``points`` (n, 3), the coordinates of the unknowns: from :data:`ND_MIN_UNKNOWNS`
    unknowns the fill-reducing ordering is :func:`.ordering.geometric_nested_dissection`
    instead of CHOLMOD's AMD (the 1.15M-tetrahedron Laplacian of the paper-scale
    pipeline, ``benchmarks/bench_fibers.py --factor``: 225k unknowns 9.7 → 6.4 s,
    144k unknowns 3.05 → 2.6 s, same solution to 1e-13; on surfaces AMD is faster:
    a 1M-triangle Laplace–Beltrami factorisation 2.2 s with AMD, 2.9 s with it, so
    the surface solves do not pass coordinates).  ``perm``: a fill-reducing permutation of the n unknowns already computed
    (e.g. a nested dissection of a larger graph restricted to them), used as given.

    CHOLMOD (supernodal, AMD ordering; through cvxopt) — measured on the harmonic
    extension of ``benchmarks/bench_size.py``: 25k unknowns 36 ms (libigl's
    simplicial Cholesky 63 ms, AMG-CG 84 ms), 249k unknowns 0.74 s with one
    right-hand side (libigl 3.4 s, AMG-CG 1.3 s) and 0.83 s with three.  If CHOLMOD
    is missing or finds A not positive definite, libigl's Cholesky, then SuperLU.
    """
    try:
        from cvxopt import cholmod, matrix, spmatrix
    except ImportError:  # cvxopt is a dependency; tested by hiding it
        return _fallback_solver(n, rows, cols, vals, diag)
    idx = np.arange(n, dtype=np.int64)
    A = spmatrix(np.concatenate([vals, diag]), np.concatenate([rows, idx]), np.concatenate([cols, idx]), (n, n))
    if perm is None and points is not None and n >= ND_MIN_UNKNOWNS:
        from .ordering import geometric_nested_dissection

        perm = geometric_nested_dissection(points, rows, cols)
    try:
        if perm is not None:
            # only the ordering given: CHOLMOD's default also runs AMD to keep the better of
            # the two (0.65 s → 0.17 s for the 225k unknowns of the paper-scale mesh)
            saved = cholmod.options.get("nmethods")
            cholmod.options["nmethods"] = 1
            try:
                F = cholmod.symbolic(A, p=matrix(np.asarray(perm, np.int64).astype(int)), uplo="L")
            finally:
                if saved is None:
                    cholmod.options.pop("nmethods", None)
                else:
                    cholmod.options["nmethods"] = saved
        else:
            F = cholmod.symbolic(A, uplo="L")
        cholmod.numeric(A, F)
    except ArithmeticError:   # not positive definite (CHOLMOD's report)
        return _fallback_solver(n, rows, cols, vals, diag)

    def solve(b):
        B = matrix(np.asfortranarray(np.asarray(b, np.float64).reshape(n, -1)))
        cholmod.solve(F, B)
        return np.asarray(B)

    return solve


#: unknowns from which the tetrahedral Laplace problems (``fibers``, ``coordinates``) are
#: solved by conjugate gradients preconditioned with smoothed-aggregation AMG (pyamg)
#: instead of a sparse Cholesky factorisation, whose fill grows as n^(4/3) in 3-D: the
#: 4.9M-tetrahedron LV (722k unknowns) was killed past 12 GB; AMG-CG: set-up 7 s, 5.5 s
#: and 17 iterations per right-hand side, 2.0 GB peak for the whole script.  Below, the
#: factorisation is faster (107k unknowns: 1.6 s against 2.0 s set-up + 0.7 s per solve)
ITERATIVE_MIN_UNKNOWNS = 300_000
#: relative residual of the AMG-CG solves (107k unknowns: within 1.4e-10 of the Cholesky
#: solution of a 0..1 problem)
ITERATIVE_RTOL = 1e-10
#: CG iterations before the solve is declared not converging (the factorisation then)
ITERATIVE_MAXITER = 400


def amg_solver(n: int, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, diag: np.ndarray):
    """A solver ``b (n, d) -> x`` for the SPD matrix of :func:`_cholesky` (strictly lower
    triangle as triplets, diagonal) by AMG-preconditioned CG, one column at a time, the
    hierarchy built once; ``None`` without pyamg.  A column that does not reach
    :data:`ITERATIVE_RTOL` in :data:`ITERATIVE_MAXITER` iterations (a mesh of very bad
    tetrahedra) is solved by the factorisation instead, built on first need."""
    try:
        import pyamg
    except ImportError:
        return None
    import scipy.sparse as sp

    L = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    A = sp.csr_matrix(L + L.T + sp.diags_array(diag, format="csr"))
    del L
    A.sort_indices()
    # the prolongation smoother's weight from local row sums, not a spectral radius estimate
    # (Lanczos: 3.7 of the 10.3 s set-up at 722k unknowns; the iterations are the same)
    ml = pyamg.smoothed_aggregation_solver(A, symmetry="hermitian", max_coarse=500,
                                           smooth=("jacobi", {"weighting": "local"}))
    exact = []

    def solve(b):
        B = np.asarray(b, np.float64).reshape(n, -1)
        X = np.empty_like(B)
        for c in range(B.shape[1]):
            bc = np.ascontiguousarray(B[:, c])
            norm = float(np.linalg.norm(bc))
            if norm == 0.0:
                X[:, c] = 0.0
                continue
            x = ml.solve(bc, tol=ITERATIVE_RTOL, accel="cg", maxiter=ITERATIVE_MAXITER)
            if not (np.all(np.isfinite(x)) and float(np.linalg.norm(bc - A @ x)) <= 10 * ITERATIVE_RTOL * norm):
                if not exact:
                    exact.append(_cholesky(n, rows, cols, vals, diag))
                x = exact[0](bc)[:, 0]
            X[:, c] = x
        return X

    return solve


def _fallback_solver(n, rows, cols, vals, diag):
    """libigl's sparse Cholesky of the same matrix, SuperLU if that fails; a matrix
    that neither can factor (singular: a vertex with no positive weight, i.e.
    degenerate triangles around it) is a mesh problem, reported as such."""
    import igl
    import scipy.sparse as sp

    L = sp.csc_matrix((vals, (rows, cols)), shape=(n, n))
    A = sp.csc_matrix(L + L.T + sp.diags_array(diag))
    data = igl.min_quad_with_fixed_data()
    try:
        ok = igl.min_quad_with_fixed_precompute(A, np.zeros(0, np.int64), sp.csc_matrix((0, n)), True, data)
    except RuntimeError:
        ok = False
    if ok is False:  # igl reports failure by return value or exception
        from scipy.sparse.linalg import splu

        try:
            lu = splu(A)
        except RuntimeError as exc:   # "Factor is exactly singular"
            from ..errors import MeshError

            raise MeshError("the Laplace–Beltrami system is singular (a vertex with no positive cotangent weight: "
                            f"degenerate triangles around it; {exc})",
                            hint="run 'cardiomesh repair', or remesh the surface") from None
        return lambda b: lu.solve(np.ascontiguousarray(np.asarray(b, np.float64).reshape(n, -1)))

    def solve(b):
        # min 0.5 z'Az + z'B  <=>  A z = -B
        b = np.ascontiguousarray(b, np.float64).reshape(n, -1)
        return igl.min_quad_with_fixed_solve(data, -b, np.zeros((0, b.shape[1])), np.zeros((0, b.shape[1])))

    return solve


def harmonic_extension(points, triangles, fixed_ids, fixed_values, region=None, robust: bool = True) -> np.ndarray:
    """One-off harmonic extension of ``fixed_values`` from ``fixed_ids``."""
    return LaplaceBeltrami(points, triangles, robust).solve(fixed_ids, fixed_values, region)


__all__ = ["LaplaceBeltrami", "harmonic_extension", "cotangent_laplacian", "stiffness_edges"]
