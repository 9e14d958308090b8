"""Rule-based myocardial fibres: the Laplace–Dirichlet rule-based (LDRB) algorithm of
Bayer, Blake, Plank & Trayanova (2012), Ann. Biomed. Eng. 40:2243, on a tagged
tetrahedral LV or bi-ventricular mesh.

Laplace fields (P1 on the tetrahedra, the stiffness assembled with numpy as its edges
and diagonal, one sparse Cholesky factorisation per Dirichlet set — the solver of
:mod:`cardiomesh_cli.kernels.laplace` — reused for every right-hand side; on large
meshes the Dirichlet sets are factored at the same time, one per idle core):

* ψ ``apex_base``: 0 at the apex, 1 on the base (the apex is the vertex farthest
  from the base in the sense of ``−Δu = 1, u = 1 on the base``, as fenicsx-ldrb
  finds it, unless given; ψ comes from the same factorisation, by a Green's function);
* φ_epi ``epi``: 1 on EPI, 0 on the endocardia; φ_lv ``lv``: 1 on the LV endocardium,
  0 on EPI and the RV endocardium; φ_rv ``rv`` likewise (one factorisation for the three);
* ``lv_rv``: 1 on the LV endocardium, 0 on the RV endocardium (bi-ventricular only;
  the rules do not use it: solved only when the fields are asked for).

Rules (the paper's Algorithm, as fenicsx-ldrb implements it), all vectorised over
points or cells: ``axis(∇ψ, v)`` is the frame [e0 circumferential, e1 apico-basal,
e2 transmural]; ``orient(Q, α, β)`` = Q·A(α)·B(β) (A rotates about e2 by the helix
angle, B about the rotated e0 by the sheet angle); ``bislerp`` is the quaternion
slerp between two frames after choosing, among the frame's four axis-sign variants,
the one closest to the target.  With d = φ_rv/(φ_lv+φ_rv)::

    Q_lv   = orient(axis(∇ψ, −∇φ_lv), α_s(d), β_s(d))        α_s(d) = α_endo (1 − 2d)
    Q_rv   = orient(axis(∇ψ,  ∇φ_rv), α_s(d), β_s(d))
    Q_endo = bislerp(Q_lv, Q_rv, d)
    Q_epi  = orient(axis(∇ψ, ∇φ_epi), α_w(φ_epi), β_w(φ_epi))  α_w(e) = α_endo (1 − e) + α_epi e
    Q      = bislerp(Q_endo, Q_epi, φ_epi)

fibre, sheet and sheet-normal are Q's columns (fenicsx-ldrb's ``f0, s0, n0``).  As in
the paper, the helix angle at depth e is the shorter rotation from α_endo to α_w(e)
taken a fraction e of the way; with |α_epi − α_endo| > 90° that shorter way changes
side where |α_w(e) − α_endo| passes 90° (e = 90/|α_epi − α_endo|), so the angle jumps
there — the paper's rule, kept (``tests/test_fibers.py`` checks the profile).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, MeshError
from ..kernels.topology import unique_sorted

DEFAULT_ANGLES = {"alpha_endo": 60.0, "alpha_epi": -60.0, "beta_endo": -65.0, "beta_epi": 25.0}


# ------------------------------------------------------------------ P1 on tetrahedra

#: the six edges (a, b) of a tetrahedron, by local corner
TET_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


def _gradient_columns(points: np.ndarray, tets: np.ndarray):
    """``(G, det)``: G (4, 3, m), G[a, d] the d-component of the gradient of corner a's
    barycentric function in every tetrahedron, and det (m,) six times the signed volume.

    Coordinate-major layout (every operation is on contiguous (m,) rows; the gather
    ``points[tets]`` and the (m, 3) cross products of the row layout cost 2× more)."""
    X = np.take(np.ascontiguousarray(points.T), np.ascontiguousarray(tets.T), axis=1)   # (3, 4, m)
    x0 = X[:, 0]
    e1, e2, e3 = X[:, 1] - x0, X[:, 2] - x0, X[:, 3] - x0
    del X, x0
    G = np.empty((4, 3, tets.shape[0]))
    for row, (a, b) in zip(G[1:], ((e2, e3), (e3, e1), (e1, e2))):     # c23, c31, c12
        np.multiply(a[1], b[2], out=row[0])
        row[0] -= a[2] * b[1]
        np.multiply(a[2], b[0], out=row[1])
        row[1] -= a[0] * b[2]
        np.multiply(a[0], b[1], out=row[2])
        row[2] -= a[1] * b[0]
    det = e1[0] * G[1, 0] + e1[1] * G[1, 1] + e1[2] * G[1, 2]
    with np.errstate(divide="ignore", invalid="ignore"):   # flat tetrahedra: reported by the callers
        G[1:] /= det
        np.add(G[1], G[2], out=G[0])
        G[0] += G[3]
    np.negative(G[0], out=G[0])
    return G, det


def tet_gradients(points: np.ndarray, tets: np.ndarray):
    """Gradients of the four barycentric functions of every tetrahedron, (m, 4, 3),
    and the signed volumes (m,)."""
    G, det = _gradient_columns(np.asarray(points, np.float64), np.asarray(tets, np.int64))
    return np.ascontiguousarray(G.transpose(2, 0, 1)), det / 6.0


@np.errstate(invalid="ignore", over="ignore")   # flat tetrahedra (non-finite gradients): reported by the callers
def _stiffness_edges(G: np.ndarray, vol: np.ndarray, tets: np.ndarray, n: int):
    """The P1 stiffness K_ij = Σ_T |T| ∇λ_i·∇λ_j as its edges and diagonal:
    ``(i, j, k, diag)`` with i < j sorted by (i, j) (every edge of the mesh once,
    K_ij = K_ji = k) and diag (n,) the K_ii.

    Ten values per tetrahedron (the six edges and four corners; K is symmetric),
    summed per edge through one sort of the edge keys — the pattern and the values at
    once, no COO → CSR conversion (which sorts 16 entries per tetrahedron and sums
    their duplicates: 1.7 s → 0.6 s on the 1.15M tetrahedra of the paper-scale pipeline)."""
    from ..kernels.topology import sort_with_order

    m = len(tets)
    av = np.abs(vol)
    Tc = np.ascontiguousarray(tets.T)                     # (4, m)
    diag = np.zeros(n)
    for a in range(4):
        ga = G[a]
        diag += np.bincount(Tc[a], av * (ga[0] * ga[0] + ga[1] * ga[1] + ga[2] * ga[2]), n)
    key = np.empty(6 * m, np.int64)
    val = np.empty(6 * m)
    for e, (a, b) in enumerate(TET_EDGES):
        s = slice(e * m, (e + 1) * m)
        np.minimum(Tc[a], Tc[b], out=key[s])
        key[s] *= n
        key[s] += np.maximum(Tc[a], Tc[b])
        ga, gb = G[a], G[b]
        np.multiply(ga[0], gb[0], out=val[s])
        val[s] += ga[1] * gb[1]
        val[s] += ga[2] * gb[2]
        val[s] *= av
    ks, order = sort_with_order(key)
    del key
    first = np.empty(len(ks), bool)
    if len(ks):
        first[0] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    k = np.add.reduceat(val[order], starts) if len(starts) else np.zeros(0)
    i, j = np.divmod(ks[starts], n)
    return i, j, k, diag


def stiffness_matrix(points: np.ndarray, tets: np.ndarray, grads=None, vol=None):
    """The P1 stiffness matrix K_ij = Σ_T |T| ∇λ_i·∇λ_j (CSR with sorted indices,
    symmetric positive semi-definite), from :func:`_stiffness_edges`."""
    P = np.asarray(points, np.float64)
    T = np.ascontiguousarray(tets, np.int64)
    if grads is None:
        G, det = _gradient_columns(P, T)
        vol = det / 6.0
    else:
        G = np.ascontiguousarray(np.asarray(grads).transpose(1, 2, 0))
    return _edges_to_csr(len(P), *_stiffness_edges(G, vol, T, len(P)))


def _edges_to_csr(n: int, i, j, k, diag):
    """K (CSR, sorted indices) from its edges (i < j sorted by (i, j)) and diagonal."""
    import scipy.sparse as sp

    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
    U = sp.csr_matrix((k, j, indptr), shape=(n, n))
    K = sp.csr_matrix(U + U.T.tocsr() + sp.diags_array(diag, format="csr"))
    K.sort_indices()
    return K


class TetLaplace:
    """Dirichlet problems ``K u = b`` on a tetrahedral mesh, one factorisation per
    Dirichlet set (cached), every right-hand side solved with it.

    K is kept as its edges and diagonal (:func:`_stiffness_edges`); each Dirichlet
    elimination (K_uu's lower triangle and diagonal, the coupling K_uk) is taken from
    them directly, like :class:`~cardiomesh_cli.kernels.laplace.LaplaceBeltrami`'s
    (``K`` itself, CSR, is built only when asked)."""

    def __init__(self, points, tets):
        self.points = np.ascontiguousarray(points, np.float64)
        self.tets = np.ascontiguousarray(tets, np.int64)
        self.n = len(self.points)
        self._G, det = _gradient_columns(self.points, self.tets)
        self.vol = det / 6.0
        self.edges = _stiffness_edges(self._G, self.vol, self.tets, self.n)
        self._K = None
        self._grads = None
        self._fact: dict[bytes, tuple] = {}
        self._order: np.ndarray | None = None

    @property
    def K(self):
        """The stiffness matrix (CSR, sorted indices)."""
        if self._K is None:
            self._K = _edges_to_csr(self.n, *self.edges)
        return self._K

    @property
    def grads(self) -> np.ndarray:
        """(m, 4, 3) barycentric gradients (:func:`tet_gradients`'s layout)."""
        if self._grads is None:
            self._grads = np.ascontiguousarray(self._G.transpose(2, 0, 1))
        return self._grads

    def _ordering(self) -> np.ndarray | None:
        """A nested-dissection ordering of all the vertices (computed once, restricted
        to the free vertices of each Dirichlet set: a separator of the whole graph is
        one of every subgraph), or ``None`` on a mesh too small for it to pay."""
        from ..kernels.laplace import ND_MIN_UNKNOWNS

        if self.n < ND_MIN_UNKNOWNS:
            return None
        if self._order is None:
            from ..kernels.ordering import geometric_nested_dissection

            i, j = self.edges[0], self.edges[1]
            self._order = geometric_nested_dissection(self.points, j, i)
        return self._order

    def lumped_mass(self) -> np.ndarray:
        return np.bincount(self.tets.ravel(), np.repeat(np.abs(self.vol) / 4.0, 4), self.n)

    def _factor(self, fixed: np.ndarray):
        key = fixed.tobytes()
        if key not in self._fact:
            from ..kernels import laplace
            from ..kernels.laplace import ND_MIN_UNKNOWNS, _cholesky

            i, j, k, diag = self.edges
            free = np.ones(self.n, bool)
            free[fixed] = False
            u_ids = np.flatnonzero(free)
            nu = len(u_ids)
            uidx = np.full(self.n, -1, np.int64)
            uidx[u_ids] = np.arange(nu)
            ui, uj = uidx[i], uidx[j]
            fi, fj = ui >= 0, uj >= 0
            both = fi & fj
            # K_uu's strictly lower triangle: i < j, so uidx[j] > uidx[i]
            rows, cols, vals = uj[both], ui[both], k[both]
            to_i, to_j = fi & ~fj, fj & ~fi              # one end free, the other fixed
            coupling = (np.concatenate([ui[to_i], uj[to_j]]), np.concatenate([j[to_i], i[to_j]]),
                        np.concatenate([k[to_i], k[to_j]]))
            del ui, uj, fi, fj, both, to_i, to_j
            solver = None
            if nu >= laplace.ITERATIVE_MIN_UNKNOWNS:  # a factorisation's fill is beyond memory
                solver = laplace.amg_solver(nu, rows, cols, vals, diag[u_ids])
            if solver is None and nu:
                order, perm = self._ordering(), None
                if order is not None and nu >= ND_MIN_UNKNOWNS:
                    perm = uidx[order]
                    perm = perm[perm >= 0]
                solver = _cholesky(nu, rows, cols, vals, diag[u_ids], perm=perm)
            self._fact[key] = (u_ids, coupling, solver)
        return self._fact[key]

    def solve(self, fixed_ids, fixed_values, load=None) -> np.ndarray:
        """u (n,) or (n, d): K u = load on the free vertices, u = fixed_values on
        fixed_ids (last value wins on repeats)."""
        from ..kernels.topology import unique_sorted

        fixed_ids = np.asarray(fixed_ids, np.int64).reshape(-1)
        vals = np.asarray(fixed_values, np.float64)
        scalar = vals.ndim == 1
        vals = vals.reshape(len(fixed_ids), -1)
        d = vals.shape[1]
        y = np.zeros((self.n, d))
        y[fixed_ids] = vals
        u_ids, (crow, ccol, ck), solver = self._factor(unique_sorted(fixed_ids))
        nu = len(u_ids)
        # K_uu u_u = load_u − K_uk y_k
        rhs = np.empty((nu, d))
        for c in range(d):
            rhs[:, c] = -np.bincount(crow, ck * y[ccol, c], nu)
        if load is not None:
            rhs += np.asarray(load, np.float64).reshape(self.n, -1)[u_ids]
        u = y
        if nu:
            u[u_ids] = solver(rhs)
        if not np.all(np.isfinite(u)):
            raise MeshError("the Laplace solve on the tetrahedra gave non-finite values (degenerate tetrahedra?)")
        return u[:, 0] if scalar else u

    def cell_gradient(self, u: np.ndarray) -> np.ndarray:
        """∇u per tetrahedron (m, 3) (or (m, d, 3) for u (n, d))."""
        return _cell_gradient_columns(self._G, self.tets, u)

    def point_average(self, cell_values: np.ndarray) -> np.ndarray:
        return point_average(self.tets, self.vol, self.n, cell_values)


def _cell_gradient_columns(G: np.ndarray, tets: np.ndarray, u: np.ndarray) -> np.ndarray:
    """∇u per tetrahedron from the (4, 3, m) gradients: (m, 3) for u (n,), (m, d, 3) for u (n, d)."""
    U = u.reshape(len(u), -1)
    m, d = len(tets), U.shape[1]
    out = np.zeros((m, d, 3))
    Tc = np.ascontiguousarray(tets.T)
    for c in range(d):
        uc = np.ascontiguousarray(U[:, c])
        acc = np.zeros((3, m))
        for a in range(4):
            ua = np.take(uc, Tc[a])
            for x in range(3):
                acc[x] += ua * G[a, x]
        out[:, c, :] = acc.T
    return out[:, 0, :] if u.ndim == 1 else out


def cell_gradient(points, tets, u: np.ndarray, grads=None) -> np.ndarray:
    """∇u per tetrahedron of a P1 field u (n,) -> (m, 3), or (n, d) -> (m, d, 3)."""
    tets = np.ascontiguousarray(tets, np.int64)
    if grads is None:
        G, _ = _gradient_columns(np.asarray(points, np.float64), tets)
    else:
        G = np.ascontiguousarray(np.asarray(grads).transpose(1, 2, 0))
    return _cell_gradient_columns(G, tets, np.asarray(u, np.float64))


def point_average(tets, vol, n: int, cell_values: np.ndarray) -> np.ndarray:
    """Volume-weighted average of per-cell values at the vertices (one bincount per
    corner and component: no (4m,) repeats)."""
    flat = cell_values.reshape(len(tets), -1)
    Tc = np.ascontiguousarray(np.asarray(tets, np.int64).T)
    wt = np.abs(vol)
    tot = np.zeros(n)
    for a in range(4):
        tot += np.bincount(Tc[a], wt, n)
    out = np.zeros((n, flat.shape[1]))
    for c in range(flat.shape[1]):
        wc = wt * flat[:, c]
        col = np.zeros(n)
        for a in range(4):
            col += np.bincount(Tc[a], wc, n)
        out[:, c] = col
    with np.errstate(invalid="ignore", divide="ignore"):
        out /= tot[:, None]
    return out.reshape((n,) + cell_values.shape[1:])


# ------------------------------------------------------------------ rotations (vectorised)


def _unit(v: np.ndarray, eps: float = 1e-300) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > eps, v / np.maximum(n, eps), 0.0)


def _any_perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit row of u."""
    a = np.zeros_like(u)
    k = np.argmin(np.abs(u), axis=1)
    a[np.arange(len(u)), k] = 1.0
    return _unit(np.cross(u, a))


def _axis_e1(u: np.ndarray) -> np.ndarray:
    """e1 of :func:`axis`: u/|u|, (0, 0, 1) where u vanishes."""
    e1 = _unit(u)
    bad1 = ~np.any(e1 != 0, axis=1)
    if bad1.any():
        e1[bad1] = np.array([0.0, 0.0, 1.0])
    return e1


def axis(u: np.ndarray, v: np.ndarray, e1: np.ndarray | None = None) -> np.ndarray:
    """Frames (k, 3, 3) with columns [e0 = e1 × e2, e1 = u/|u|, e2 = v ⊥ e1] (paper's axis).
    A vanishing u or v (a critical point of a field) falls back to a perpendicular.
    ``e1``: :func:`_axis_e1` of u, when already computed (the rules use one u thrice)."""
    if e1 is None:
        e1 = _axis_e1(u)
    e2 = _unit(v - np.einsum("ij,ij->i", e1, v)[:, None] * e1)
    bad2 = ~np.any(e2 != 0, axis=1)
    if bad2.any():
        e2[bad2] = _any_perpendicular(e1[bad2])
    e0 = _unit(np.cross(e1, e2))
    return np.stack([e0, e1, e2], axis=2)


def orient(Q: np.ndarray, alpha_deg: np.ndarray, beta_deg: np.ndarray) -> np.ndarray:
    """Q·A(α)·B(β): the helix rotation about e2, then the sheet rotation about the fibre."""
    a, b = np.radians(alpha_deg), np.radians(beta_deg)
    k = len(Q)
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    ca, sa, cb, sb = (np.broadcast_to(x, (k,)) for x in (ca, sa, cb, sb))
    AB = np.zeros((k, 3, 3))
    # A = [[c, -s, 0], [s, c, 0], [0, 0, 1]], B = [[1, 0, 0], [0, cb, sb], [0, -sb, cb]]
    AB[:, 0, 0] = ca
    AB[:, 1, 0] = sa
    AB[:, 0, 1] = -sa * cb
    AB[:, 1, 1] = ca * cb
    AB[:, 2, 1] = -sb
    AB[:, 0, 2] = -sa * sb
    AB[:, 1, 2] = ca * sb
    AB[:, 2, 2] = cb
    return np.einsum("kij,kjl->kil", Q, AB)


def rot2quat(Q: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices (k, 3, 3) (Shepperd's branches)."""
    k = len(Q)
    q = np.empty((k, 4))
    t = Q[:, 0, 0] + Q[:, 1, 1] + Q[:, 2, 2]
    d0, d1, d2 = Q[:, 0, 0], Q[:, 1, 1], Q[:, 2, 2]
    c0 = t > 0
    c1 = ~c0 & (d0 > d1) & (d0 > d2)
    c2 = ~c0 & ~c1 & (d1 > d2)
    c3 = ~c0 & ~c1 & ~c2
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.sqrt(1.0 + t[c0])
        s = 0.5 / r
        Qc = Q[c0]
        q[c0] = np.stack([0.5 * r, (Qc[:, 2, 1] - Qc[:, 1, 2]) * s, (Qc[:, 0, 2] - Qc[:, 2, 0]) * s,
                          (Qc[:, 1, 0] - Qc[:, 0, 1]) * s], 1)
        Qc = Q[c1]
        s = 2 * np.sqrt(1.0 + Qc[:, 0, 0] - Qc[:, 1, 1] - Qc[:, 2, 2])
        q[c1] = np.stack([(Qc[:, 2, 1] - Qc[:, 1, 2]) / s, 0.25 * s, (Qc[:, 0, 1] + Qc[:, 1, 0]) / s,
                          (Qc[:, 0, 2] + Qc[:, 2, 0]) / s], 1)
        Qc = Q[c2]
        s = 2 * np.sqrt(1.0 + Qc[:, 1, 1] - Qc[:, 0, 0] - Qc[:, 2, 2])
        q[c2] = np.stack([(Qc[:, 0, 2] - Qc[:, 2, 0]) / s, (Qc[:, 0, 1] + Qc[:, 1, 0]) / s, 0.25 * s,
                          (Qc[:, 1, 2] + Qc[:, 2, 1]) / s], 1)
        Qc = Q[c3]
        s = 2 * np.sqrt(1.0 + Qc[:, 2, 2] - Qc[:, 0, 0] - Qc[:, 1, 1])
        q[c3] = np.stack([(Qc[:, 1, 0] - Qc[:, 0, 1]) / s, (Qc[:, 0, 2] + Qc[:, 2, 0]) / s,
                          (Qc[:, 1, 2] + Qc[:, 2, 1]) / s, 0.25 * s], 1)
    return _unit(q)


def quat2rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    Q = np.empty((len(q), 3, 3))
    Q[:, 0, 0] = 1 - 2 * (y * y + z * z)
    Q[:, 1, 0] = 2 * (x * y + w * z)
    Q[:, 2, 0] = 2 * (x * z - w * y)
    Q[:, 0, 1] = 2 * (x * y - w * z)
    Q[:, 1, 1] = 1 - 2 * (x * x + z * z)
    Q[:, 2, 1] = 2 * (y * z + w * x)
    Q[:, 0, 2] = 2 * (x * z + w * y)
    Q[:, 1, 2] = 2 * (y * z - w * x)
    Q[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return Q


def slerp(q1: np.ndarray, q2: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (the shorter arc), renormalised."""
    t = np.broadcast_to(np.asarray(t, np.float64), (len(q1),))[:, None]
    dot = np.einsum("ij,ij->i", q1, q2)
    q2 = np.where(dot[:, None] < 0, -q2, q2)
    dot = np.abs(dot)[:, None]
    near = dot >= 0.9999
    ang = np.arccos(np.clip(dot, -1.0, 1.0))
    s = np.sin(ang)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(near, 1 - t, np.sin(ang * (1 - t)) / np.where(near, 1.0, s))
        b = np.where(near, t, np.sin(ang * t) / np.where(near, 1.0, s))
    return _unit(a * q1 + b * q2)


def bislerp(Qa: np.ndarray, Qb: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The paper's bislerp: of Qa's four axis-sign variants (quaternion qa·{1, i, j, k})
    the one closest to Qb, slerped towards Qb by t."""
    qa, qb = rot2quat(Qa), rot2quat(Qb)
    a, b, c, d = qa.T
    cand = np.stack([qa, np.stack([-b, a, d, -c], 1), np.stack([-c, -d, a, b], 1),
                     np.stack([-d, c, -b, a], 1)], 1)          # (k, 4 variants, 4)
    dots = np.abs(np.einsum("kvi,ki->kv", cand, qb))
    best = np.argmax(dots, axis=1)
    qm = cand[np.arange(len(qa)), best]
    return quat2rot(slerp(qm, qb, t))


def ldrb_frames(grad_ab, grad_lv, grad_epi, epi, alpha_endo, alpha_epi, beta_endo, beta_epi,
                lv=None, rv=None, grad_rv=None) -> np.ndarray:
    """The rules: frames (k, 3, 3), columns fibre, sheet, sheet-normal.  Without ``rv``
    (an LV mesh) Q_endo is Q_lv (d = 0)."""
    epi = np.clip(np.asarray(epi, np.float64), 0.0, 1.0)
    if rv is None:
        depth = np.zeros(len(epi))
    else:
        s = lv + rv
        with np.errstate(invalid="ignore", divide="ignore"):
            depth = np.where(s < 1e-12, 0.5, rv / np.where(s < 1e-12, 1.0, s))
        depth = np.clip(depth, 0.0, 1.0)
    alpha_s = alpha_endo * (1 - depth) - alpha_endo * depth
    beta_s = beta_endo * (1 - depth) - beta_endo * depth
    alpha_w = alpha_endo * (1 - epi) + alpha_epi * epi
    beta_w = beta_endo * (1 - epi) + beta_epi * epi
    e1 = _axis_e1(grad_ab)
    Q_endo = orient(axis(grad_ab, -grad_lv, e1), alpha_s, beta_s)
    if rv is not None:
        Q_rv = orient(axis(grad_ab, grad_rv, e1), alpha_s, beta_s)
        Q_endo = bislerp(Q_endo, Q_rv, depth)
    Q_epi = orient(axis(grad_ab, grad_epi, e1), alpha_w, beta_w)
    return bislerp(Q_endo, Q_epi, epi)


# ------------------------------------------------------------------ the algorithm on a mesh


@dataclass
class FibreResult:
    fiber: np.ndarray
    sheet: np.ndarray
    normal: np.ndarray
    space: str
    fields: dict[str, np.ndarray] = field(default_factory=dict)   # point Laplace fields
    apex: int = -1
    cell: tuple | None = None        # (fiber, sheet, normal) per cell when asked as well


def face_nodes(mesh, tags) -> np.ndarray:
    ft = mesh.face_tags if mesh.face_tags is not None else np.zeros(mesh.n_faces, np.int32)
    from ..kernels.topology import unique_sorted

    return unique_sorted(np.asarray(mesh.faces[np.isin(ft, list(tags))], np.int64))


def check_ldrb_input(mesh, base, endo, epi, rv_endo=(), path=None) -> None:
    """The preconditions: a tetrahedral mesh with tagged boundary faces, the tags
    given, present and disjoint, finite coordinates."""
    from ..mesh import VolumeMesh

    if not isinstance(mesh, VolumeMesh):
        raise InputError("is a surface; this command needs a tetrahedral volume mesh", path,
                         hint="mesh it first with 'cardiomesh tetmesh'")
    if mesh.cell_type != "tetra":
        raise InputError("this command needs a tetrahedral mesh (this one has hexahedra)", path)
    if mesh.n_cells == 0:
        raise InputError("the mesh has no tetrahedra", path)
    if not np.all(np.isfinite(mesh.points)):
        raise InputError("non-finite point coordinates (NaN or inf)", path)
    if mesh.n_faces == 0 or mesh.face_tags is None:
        raise InputError("no tagged boundary faces: fibres need BASE, ENDO and EPI face tags", path,
                         hint="tag the wall surface before meshing (e.g. 'cardiomesh sample lv-tets' has 5 BASE, 6 ENDO, 7 EPI)")
    groups = [("--base", list(base)), ("--endo", list(endo)), ("--epi", list(epi)), ("--rv-endo", list(rv_endo))]
    for opt, tags in groups[:3]:
        if not tags:
            raise InputError(f"give {opt}: the face tag(s) of that boundary", path)
    present = set(map(int, unique_sorted(mesh.face_tags)))
    for opt, tags in groups:
        missing = [t for t in tags if t not in present]
        if missing:
            raise InputError(f"{opt} tag {', '.join(map(str, missing))} not on the mesh's boundary faces", path,
                             hint="face tags present: " + (", ".join(map(str, sorted(present))) or "none"))
    for i in range(4):
        for j in range(i + 1, 4):
            both = set(groups[i][1]) & set(groups[j][1])
            if both:
                raise InputError(f"tag {sorted(both)[0]} is in both {groups[i][0]} and {groups[j][0]}", path)


#: from this many points the Laplace problems of different Dirichlet sets are solved at
#: the same time, one per core (forked children, when a second core is idle): CHOLMOD's
#: numeric factorisation is single-threaded here (cvxopt's OpenBLAS is a
#: SINGLE_THREADED build), and the problems are independent
PARALLEL_MIN_POINTS = 50000


def _solve_problems(lap: TetLaplace, problems: list) -> list:
    """``[fn(lap) for width, unknowns, fn in problems]`` (each as an (n, width) array), the
    problems split over the idle cores (:func:`~cardiomesh_cli.kernels.parallel.forked_fill`:
    the same values as one process, the same bits: each problem is computed whole by
    one process) on meshes from :data:`PARALLEL_MIN_POINTS` points."""
    if len(problems) < 2 or lap.n < PARALLEL_MIN_POINTS:
        return [fn(lap).reshape(lap.n, -1) for _, _, fn in problems]
    from ..kernels.parallel import forked_fill, process_workers

    workers = min(len(problems), process_workers())
    if workers < 2:
        return [fn(lap).reshape(lap.n, -1) for _, _, fn in problems]
    from ..kernels import laplace

    if min(u for _, u, _ in problems) < laplace.ITERATIVE_MIN_UNKNOWNS:
        lap._ordering()                  # once, shared by the children (for the factorisations)
    offsets = np.cumsum([0] + [w for w, _, _ in problems])
    # the costliest first, each to the share with the least work so far (cost ~ unknowns^1.5)
    shares: list[list[int]] = [[] for _ in range(workers)]
    load = np.zeros(workers)
    for k in sorted(range(len(problems)), key=lambda k: -problems[k][1]):
        w = int(np.argmin(load))
        shares[w].append(k)
        load[w] += float(problems[k][1]) ** 1.5

    def run(share, out):
        for k in share:
            out[:, offsets[k]:offsets[k + 1]] = problems[k][2](lap).reshape(lap.n, -1)

    out = forked_fill(lap.n, int(offsets[-1]), shares, run)
    return [out[:, offsets[k]:offsets[k + 1]] for k in range(len(problems))]


def laplace_fields(lap: TetLaplace, mesh, base, endo, epi, rv_endo=(), apex_point=None, transmural: bool = True,
                   lv_rv: bool = True):
    """The point Laplace fields of the algorithm and the apex vertex (``transmural=False``:
    ψ only; ``lv_rv=False``: no ``lv_rv`` field, which the rules do not use — its
    Dirichlet set is a factorisation of its own, ~3.5 s of the 1.15M-tetrahedron
    bi-ventricular mesh).  The Dirichlet sets (base; endocardia + EPI; the two
    endocardia) are independent problems: on large meshes they are solved at the
    same time (:func:`_solve_problems`)."""
    base_n, lv_n, epi_n = face_nodes(mesh, base), face_nodes(mesh, endo), face_nodes(mesh, epi)
    rv_n = face_nodes(mesh, rv_endo) if rv_endo else np.zeros(0, np.int64)
    given = None
    if apex_point is not None:
        given = int(np.argmin(np.linalg.norm(mesh.points - np.asarray(apex_point, np.float64), axis=1)))

    def apex_base(lap):
        """ψ and the apex indicator (1 at the apex), from one factorisation (the base set)."""
        apex = given
        if apex is None:
            # the vertex farthest from the base: max of −Δu = 1, u = 1 on the base (fenicsx-ldrb's rule)
            u = lap.solve(base_n, np.ones(len(base_n)), load=lap.lumped_mass())
            apex = int(np.argmax(u))
        if np.isin(apex, base_n):
            raise InputError("the apex is on the base; give `apex` (a point away from the base)", param="apex")
        # ψ (1 on the base, 0 at the apex, harmonic elsewhere) from the same factorisation:
        # ψ = 1 − g / g(apex) with K g = e_apex, g = 0 on the base (the constant 1 is harmonic
        # with the base data, and g's only source is at the apex, where ψ is then 0)
        e_apex = np.zeros(lap.n)
        e_apex[apex] = 1.0
        g = lap.solve(base_n, np.zeros(len(base_n)), load=e_apex)
        psi = 1.0 - g / g[apex]
        psi[base_n] = 1.0
        return np.stack([psi, e_apex], 1)

    problems = [(2, lap.n - len(base_n), apex_base)]
    # one Dirichlet set (all endocardia and EPI) for φ_epi, φ_lv (and φ_rv): later sets win on shared nodes
    ids = np.concatenate([lv_n, rv_n, epi_n])
    cols = np.zeros((len(ids), 3))
    cols[:len(lv_n), 1] = 1.0
    cols[len(lv_n):len(lv_n) + len(rv_n), 2] = 1.0
    cols[len(lv_n) + len(rv_n):, 0] = 1.0
    if not len(rv_n):
        cols = cols[:, :2]
    if transmural:
        problems.append((cols.shape[1], lap.n - len(ids), lambda lap: lap.solve(ids, cols)))
    if transmural and len(rv_n) and lv_rv:
        problems.append((1, lap.n - len(rv_n) - len(lv_n), lambda lap: lap.solve(
            np.concatenate([rv_n, lv_n]), np.concatenate([np.zeros(len(rv_n)), np.ones(len(lv_n))]))))
    sols = _solve_problems(lap, problems)
    apex = int(np.flatnonzero(sols[0][:, 1] == 1.0)[0])
    fields = {"apex_base": np.ascontiguousarray(sols[0][:, 0])}
    if not transmural:
        return fields, apex
    sol = sols[1]
    fields["epi"], fields["lv"] = np.ascontiguousarray(sol[:, 0]), np.ascontiguousarray(sol[:, 1])
    if len(rv_n):
        fields["rv"] = np.ascontiguousarray(sol[:, 2])
    if len(sols) > 2:
        fields["lv_rv"] = np.ascontiguousarray(sols[2][:, 0])
    return fields, apex


def _frames(lap, fields, where: str, angles, biv: bool, cell_grads=None):
    """(fibre, sheet, normal) per point or cell; ``cell_grads``: the fields' cell gradients
    (m, k, 3) when already computed (a point run that writes cell fibres too)."""
    names = ["apex_base", "lv", "epi"] + (["rv"] if biv else [])
    U = np.stack([fields[k] for k in names], 1)
    G = lap.cell_gradient(U) if cell_grads is None else cell_grads    # (m, k, 3)
    if where == "point":
        G = lap.point_average(G)
        S = U
    else:
        S = U[lap.tets].mean(1)
    Q = ldrb_frames(G[:, 0], G[:, 1], G[:, 2], S[:, 2], angles["alpha_endo"], angles["alpha_epi"],
                    angles["beta_endo"], angles["beta_epi"],
                    lv=S[:, 1] if biv else None, rv=S[:, 3] if biv else None, grad_rv=G[:, 3] if biv else None)
    return Q[:, :, 0].copy(), Q[:, :, 1].copy(), Q[:, :, 2].copy()


def ldrb(mesh, base, endo, epi, rv_endo=(), *, alpha_endo=60.0, alpha_epi=-60.0, beta_endo=-65.0,
         beta_epi=25.0, space: str = "point", apex_point=None, also_cells: bool = False,
         all_fields: bool = True, path=None) -> FibreResult:
    """LDRB fibres on a tagged tetrahedral mesh (see the module docstring).
    ``all_fields=False``: ``fields`` holds only those the rules use (no ``lv_rv``,
    a Laplace problem solved for checking only)."""
    if space not in ("point", "cell"):
        raise InputError(f"space {space!r}: use point or cell", param="space")
    angles = {"alpha_endo": float(alpha_endo), "alpha_epi": float(alpha_epi),
              "beta_endo": float(beta_endo), "beta_epi": float(beta_epi)}
    for k, v in angles.items():
        if not np.isfinite(v):
            raise InputError(f"{k} must be a finite angle in degrees", param=k)
    check_ldrb_input(mesh, base, endo, epi, rv_endo, path)
    lap = TetLaplace(mesh.points, mesh.cells)
    flat = int(np.sum(~(np.abs(lap.vol) > 0)))
    if flat:
        raise MeshError(f"{flat} tetrahedra have zero volume: the Laplace problems are not defined on them", path)
    fields, apex = laplace_fields(lap, mesh, base, endo, epi, rv_endo, apex_point, lv_rv=all_fields)
    biv = "rv" in fields
    both = also_cells and space == "point"
    Gc = None
    if both:
        names = ["apex_base", "lv", "epi"] + (["rv"] if biv else [])
        Gc = lap.cell_gradient(np.stack([fields[k] for k in names], 1))
    f, s, n = _frames(lap, fields, space, angles, biv, Gc)
    cell = _frames(lap, fields, "cell", angles, biv, Gc) if both else None
    return FibreResult(f, s, n, space, fields, apex, cell)


def with_fibres(mesh, res: FibreResult, save_fields: bool = False):
    """A copy of the mesh with the fibre arrays (and the Laplace fields)."""
    out = mesh.copy()
    target = out.point_data if res.space == "point" else out.cell_data
    target["fiber"], target["sheet"], target["normal"] = res.fiber, res.sheet, res.normal
    if res.cell is not None:
        out.cell_data["fiber"], out.cell_data["sheet"], out.cell_data["normal"] = res.cell
    if save_fields:
        for k, v in res.fields.items():
            out.point_data[f"ldrb_{k}"] = v
    return out


def helix_angle(fiber: np.ndarray, circumferential: np.ndarray, longitudinal: np.ndarray) -> np.ndarray:
    """Helix angle (degrees, in (−90, 90]) of fibre lines against a local frame:
    atan2(f·l, f·c), the fibre's sign ignored."""
    a = np.degrees(np.arctan2(np.einsum("ij,ij->i", fiber, longitudinal),
                              np.einsum("ij,ij->i", fiber, circumferential)))
    return (a + 90.0) % 180.0 - 90.0


def transmural_helix(mesh, fiber, space: str, transmural, apex_base):
    """Helix angle per point/cell against the Laplace frame: circumferential
    e0 = ∇ψ × ∇φ_epi, longitudinal ∇ψ ⊥ ∇φ_epi (for the report's histogram)."""
    grads, vol = tet_gradients(mesh.points, mesh.cells)
    G = cell_gradient(mesh.points, mesh.cells, np.stack([apex_base, transmural], 1), grads)
    if space == "point":
        G = point_average(mesh.cells, vol, mesh.n_points, G)
    Q = axis(G[:, 0], G[:, 1])
    return helix_angle(fiber, Q[:, :, 0], Q[:, :, 1])


__all__ = ["compute_fibers", "ldrb", "with_fibres", "TetLaplace", "axis", "orient", "bislerp", "rot2quat", "quat2rot",
           "ldrb_frames", "helix_angle", "FibreResult", "DEFAULT_ANGLES", "check_ldrb_input"]


def compute_fibers(mesh, base, endo, epi, rv_endo=(), *, alpha_endo=60.0, alpha_epi=-60.0, beta_endo=-65.0,
                   beta_epi=25.0, space="point", save_fields=False, apex=None, also_cells=False, path=None):
    """A copy of the tetrahedral ``mesh`` with unit, orthogonal ``fiber``, ``sheet`` and
    ``normal`` arrays per point or per cell (and the Laplace fields ``ldrb_*`` when
    ``save_fields``)."""
    res = ldrb(mesh, list(base), list(endo), list(epi), list(rv_endo or ()), alpha_endo=alpha_endo,
               alpha_epi=alpha_epi, beta_endo=beta_endo, beta_epi=beta_epi, space=space, apex_point=apex,
               also_cells=also_cells, all_fields=save_fields, path=path)
    return with_fibres(mesh, res, save_fields)
