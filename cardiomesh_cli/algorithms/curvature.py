"""Curvature of a surface: mean / Gaussian / principal curvatures by a vectorised
quadric fit (libigl's fit or the discrete operators on request), signed with respect
to the triangles' orientation (a sphere with outward normals has positive curvatures)."""

from __future__ import annotations

import numpy as np
from ..errors import InputError
from ..kernels.point_fields import fill_invalid, smooth_point_field


CURVATURE_KINDS = ("mean", "gaussian", "min", "max")
#: bounds of the fit's neighbourhood (rings) and of the smoothing passes: each costs a pass over
#: the whole surface, and a radius of 100 rings already spans a heart at 1 mm edges (an unbounded
#: count from a script or a pipeline file would run for hours)
MAX_RADIUS = 100
MAX_SMOOTH_ITERATIONS = 1000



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


class _Walk:
    """A row-stochastic CSR matrix (n, n) as its three arrays (``scipy.sparse``'s
    layout, int32 indices where n allows): the walk needs no ``scipy.sparse`` object."""

    __slots__ = ("indptr", "indices", "data", "shape")

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, n: int):
        self.indptr, self.indices, self.data, self.shape = indptr, indices, data, (n, n)

    def tocsr(self):
        from scipy.sparse import csr_matrix

        return csr_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def _qf_walk(F: np.ndarray, n: int, edges=None, watertight: bool = False) -> _Walk:
    """The lazy random walk P = D⁻¹(A + I) on the vertex graph (row-stochastic CSR,
    sorted columns, no duplicates), from one sort of packed keys row·n + column: of
    the edge table's edges in both directions and the diagonal when ``edges`` (a
    ``topology.EdgeInfo``, e.g. from the input check) is given; else of the half-edges
    and the diagonal where the triangles are known ``watertight`` (every edge in two
    triangles, once each way: each directed neighbour pair is one half-edge); else of
    the half-edges in both directions and the diagonal.  Repeats (an interior edge's
    two half-edges, self-loops of degenerate triangles meeting the diagonal) are
    dropped: the same matrix every way, without an edge table built here (its sort
    carries the index and its inverse, 0.1 s at 1M triangles; these keys alone, 0.03 s)."""
    it = np.int32 if n < 2**31 - 1 else np.int64   # scipy's own index type for n
    if edges is not None and len(edges.edges):
        pairs = [(edges.edges[:, 0], edges.edges[:, 1])]
        watertight = False                         # (two keys per edge: the repeats test stays)
    else:
        a = F if F.dtype == np.int64 else F.astype(np.int64)
        b = np.roll(a, -1, axis=1)                 # half-edge k of a triangle: (v_k, v_k+1)
        pairs = [(a, b)]
        watertight = watertight and len(F) > 0
    if not watertight:
        pairs.append(pairs[0][::-1])
    size = sum(u.size for u, _v in pairs)
    key = np.empty(size + n, np.int64)
    o = 0
    for u, v in pairs:
        k = key[o:o + u.size].reshape(u.shape)
        np.multiply(u, n, out=k)
        k += v
        o += u.size
    del pairs
    key[size:] = np.arange(n, dtype=np.int64) * (n + 1)
    key.sort()
    if not watertight:                             # each pair once
        keep = np.empty(key.size, bool)
        keep[0] = True
        np.not_equal(key[1:], key[:-1], out=keep[1:])
        key = key[keep]
    rows = key // n                                # (a divisor constant over the array: fast)
    key -= rows * n                                # now the columns
    cnt = np.bincount(rows, minlength=n)
    del rows
    indptr = np.zeros(n + 1, it)
    np.cumsum(cnt, out=indptr[1:])
    return _Walk(indptr, key.astype(it), np.repeat(1.0 / cnt, cnt), n)


_MATVECS: list = []


def _csr_matvecs():
    """``scipy.sparse``'s compiled kernel Y += A X of a CSR A and dense X, Y
    (``_sparsetools.csr_matvecs``), or None where it cannot be had.

    The kernel is one compiled module inside ``scipy.sparse``; importing it the usual
    way runs the whole package's ``__init__`` (0.06-0.18 s of a 0.4 s command), so
    it is loaded from its file alone unless ``scipy.sparse`` is imported already,
    and from the package as usual if that fails."""
    if _MATVECS:
        return _MATVECS[0]
    import sys

    mod = sys.modules.get("scipy.sparse._sparsetools")
    if mod is None and "scipy.sparse" not in sys.modules:
        try:
            import importlib.machinery
            import importlib.util
            import os

            spec = importlib.util.find_spec("scipy")   # locates the package, runs none of it
            for root in (spec.submodule_search_locations or []) if spec else []:
                folder = os.path.join(root, "sparse")
                for suffix in importlib.machinery.EXTENSION_SUFFIXES:
                    path = os.path.join(folder, "_sparsetools" + suffix)
                    if os.path.isfile(path):
                        loader = importlib.machinery.ExtensionFileLoader("scipy.sparse._sparsetools", path)
                        mspec = importlib.util.spec_from_file_location("scipy.sparse._sparsetools", path,
                                                                       loader=loader)
                        mod = importlib.util.module_from_spec(mspec)
                        loader.exec_module(mod)
                        break
                if mod is not None:
                    break
        except Exception:  # noqa: BLE001 - any trouble: the package's own import below
            mod = None
    if mod is None:
        try:
            from scipy.sparse import _sparsetools as mod
        except ImportError:  # pragma: no cover - a scipy without it
            mod = None
    fn = getattr(mod, "csr_matvecs", None)
    if fn is not None and not _matvecs_works(fn):
        fn = None     # a private kernel whose signature or layout changed: scipy's product instead
    _MATVECS.append(fn)
    return fn


def _matvecs_works(fn) -> bool:
    """Whether ``fn`` computes Y += A X as the call in :func:`_qf_diffuse` expects (the
    kernel is private to scipy: tried once on a 2 × 2 CSR A = [[1, 2], [0, 3]] and a
    2 × 2 X, int32 and int64 indices)."""
    X = np.array([1.0, 2.0, 3.0, 4.0])
    want = np.array([1.0 + 2.0 * 3.0, 2.0 + 2.0 * 4.0, 3.0 * 3.0, 3.0 * 4.0])
    try:
        for it in (np.int32, np.int64):
            Y = np.zeros(4)
            fn(2, 2, 2, np.array([0, 2, 3], it), np.array([0, 1, 1], it), np.array([1.0, 2.0, 3.0]), X, Y)
            if not np.array_equal(Y, want):
                return False
    except Exception:  # noqa: BLE001 - any failure: not usable
        return False
    return True


def _qf_diffuse(P: _Walk, X: np.ndarray, Y: np.ndarray, steps: int) -> np.ndarray:
    """P^steps X for a CSR P and C-ordered X, Y (n, k), computed in the two buffers
    (``scipy.sparse``'s own kernel of ``P @ X`` into Y zeroed, then swapped: the same
    sums as ``P @ X``, without a fresh (n, k) array each step); returns the buffer
    holding the result."""
    csr_matvecs = _csr_matvecs()
    n, k = X.shape
    if csr_matvecs is None or P.indices.dtype != P.indptr.dtype:  # pragma: no cover
        A = P.tocsr()
        for _ in range(steps):
            X = A @ X
        return X
    from ..kernels.parallel import n_workers, ranges

    parts = min(n_workers(), 4) if n >= DIFFUSE_SPLIT_POINTS else 1
    if parts < 2:
        for _ in range(steps):
            Y.fill(0.0)
            csr_matvecs(n, n, k, P.indptr, P.indices, P.data, X.ravel(), Y.ravel())
            X, Y = Y, X
        return X
    # rows split into blocks, one thread each (the kernel releases the GIL): every row's
    # sum is the same sum in the same order, so the same bits as one call
    from concurrent.futures import ThreadPoolExecutor

    blocks = [(r0, r1, P.indptr[r0:r1 + 1] - P.indptr[r0], slice(int(P.indptr[r0]), int(P.indptr[r1])))
              for r0, r1 in ranges(n, parts)]

    with ThreadPoolExecutor(len(blocks)) as ex:
        for _ in range(steps):
            def rows(block, X=X, Y=Y):
                r0, r1, ptr, nz = block
                Yb = Y[r0:r1]
                Yb.fill(0.0)
                csr_matvecs(r1 - r0, n, k, ptr, P.indices[nz], P.data[nz], X.ravel(), Yb.ravel())

            list(ex.map(rows, blocks))
            X, Y = Y, X
    return X


#: from this many vertices each diffusion step runs on a few threads (row blocks)
DIFFUSE_SPLIT_POINTS = 50_000
#: from this many vertices the random walk is built on a thread beside the moments
WALK_THREAD_POINTS = 50_000


#: from this many vertices the quadric fits are split over the idle cores (forked
#: processes: the fits are numpy operations on blocks of 4096 vertices, which threads
#: only slow down, the GIL taken at every one)
FIT_SPLIT_POINTS = 100_000


def _fit_workers(n: int) -> int:
    """Processes for the fits of n vertices: 1 below ``FIT_SPLIT_POINTS``, else the idle cores."""
    if n < FIT_SPLIT_POINTS:
        return 1
    from ..kernels.parallel import process_workers

    return process_workers()


#: triangles per block of the normals' corner weights
_NORMAL_CHUNK = 1 << 15


def _angle_normals_into(V: np.ndarray, F: np.ndarray, out: np.ndarray, scratch: np.ndarray) -> None:
    """``out`` (n, 3) ← ``topology.vertex_normals(V, F, "angle")``, the same operations
    in the same order (the same bits), by blocks of triangles: the (corner, axis,
    triangle) weights go into ``scratch`` when it has room, not into a dozen
    temporaries of the whole surface."""
    n, m = len(V), len(F)
    Pt = np.ascontiguousarray(V.T)
    Tt = np.ascontiguousarray(F.T)
    flat = scratch.reshape(-1)
    W = flat[:9 * m].reshape(3, 3, m) if flat.size >= 9 * m else np.empty((3, 3, m))
    for lo in range(0, m, _NORMAL_CHUNK):
        X = np.take(Pt, Tt[:, lo:lo + _NORMAL_CHUNK], axis=1)      # (axis, corner, triangle)
        e = [X[:, (k + 1) % 3] - X[:, k] for k in range(3)]      # edge leaving corner k
        c = e[0]
        d = -e[2]
        fn = np.stack([c[1] * d[2] - c[2] * d[1], c[2] * d[0] - c[0] * d[2], c[0] * d[1] - c[1] * d[0]])
        dbl = np.sqrt(fn[0] * fn[0] + fn[1] * fn[1] + fn[2] * fn[2])
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(dbl > 0, fn / dbl, 0.0)
        for k in range(3):  # the corner angle: atan2(|a × b|, a · b) of the two edges at corner k
            a, b = e[k], -e[(k + 2) % 3]
            dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
            np.multiply(unit, np.arctan2(dbl, dot), out=W[k, :, lo:lo + _NORMAL_CHUNK])
    vn = np.empty((n, 3))
    for ax in range(3):
        vn[:, ax] = sum(np.bincount(Tt[k], W[k, ax], n) for k in range(3))
    norm = np.sqrt(np.einsum("ij,ij->i", vn, vn))[:, None]
    out[...] = 0.0
    np.divide(vn, norm, out=out, where=(norm > 0) & np.isfinite(norm))


def _runs(dst: np.ndarray, src: np.ndarray) -> list[tuple[slice, slice]]:
    """(dst, src) index arrays as maximal runs where both step by one: slices."""
    out, i = [], 0
    while i < len(dst):
        j = i + 1
        while j < len(dst) and dst[j] == dst[j - 1] + 1 and src[j] == src[j - 1] + 1:
            j += 1
        out.append((slice(int(dst[i]), int(dst[j - 1]) + 1), slice(int(src[i]), int(src[j - 1]) + 1)))
        i = j
    return out


#: _QF_RUNS[d][k]: the positions _QF_UP[d][k] as slices of degree d + 1 and of degree d
_QF_RUNS = [[_runs(_QF_UP[d][k], np.arange(len(_QF_EXP[d]))) for k in range(3)] for d in range(4)]


def _qf_raise(C: np.ndarray, lin: np.ndarray, d: int) -> np.ndarray:
    """Coefficients of p(x)·(lin·x) for the stacked degree-(d−1) polynomials C (p, n_{d−1}, c).
    (Each output coefficient is (x-term + y-term) + z-term, zeros where a term is
    absent, added in place over runs of consecutive positions.)"""
    runs = _QF_RUNS[d - 1]
    m = C.shape[1]
    out = np.empty((C.shape[0], len(_QF_EXP[d]), C.shape[2]))
    np.multiply(C, lin[0], out=out[:, :m])          # x·(monomial) keeps the order: the leading m rows
    out[:, m:] = 0.0
    for k in (1, 2):
        t = C * lin[k]
        for dst, src in runs[k]:
            out[:, dst] += t[:, src]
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


def _quadric_curvatures(V: np.ndarray, F: np.ndarray, radius: int, *, chunk: int = 4096, edges=None,
                        watertight: bool = False):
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
    # two (n, 38) buffers, written in place (a fresh array per product cost more in page
    # faults than the product itself): the moments and normals, and the scratch that
    # first holds the normals' corner weights, then the other side of each product
    X = np.empty((n, _QF_NM + 3))
    Y = np.empty((n, _QF_NM + 3))
    # the walk (a sort and a few whole-array passes, numpy without the GIL) on a thread
    # while this one fills the moments and the normals: the same arrays either way
    from concurrent.futures import ThreadPoolExecutor

    from ..kernels.parallel import n_workers

    threaded = n >= WALK_THREAD_POINTS and n_workers() > 1
    with ThreadPoolExecutor(1) as ex:      # (its thread starts at the first submit only)
        walk = ex.submit(_qf_walk, F, n, edges, watertight) if threaded else None
        for s in range(0, n, chunk):
            X[s:s + chunk, :_QF_NM] = _qf_moments(rt[:, s:s + chunk]).T
        _angle_normals_into(V, F, X[:, _QF_NM:], Y)
        P = walk.result() if walk is not None else _qf_walk(F, n, edges, watertight)
    X = _qf_diffuse(P, X, Y, int(radius))

    def fit(share, out) -> None:
        """out[s:e] = (κ_max, κ_min, fit ok) of the vertices s..e of a share, by chunks."""
        for s in range(share[0], share[1], chunk):
            e = min(share[1], s + chunk)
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
            out[s:e, 0] = np.where(ok, (H + root) / h, 0.0)
            out[s:e, 1] = np.where(ok, (H - root) / h, 0.0)
            out[s:e, 2] = ok

    workers = _fit_workers(n)
    if workers > 1:   # each vertex's fit is independent: the same bits, split over forked processes
        from ..kernels.parallel import forked_fill

        cut = [min(n, -(-n * k // workers // chunk) * chunk) for k in range(workers + 1)]
        res = forked_fill(n, 3, [(a, b) for a, b in zip(cut[:-1], cut[1:]) if b > a], fit)
    else:
        res = np.empty((n, 3))
        fit((0, n), res)
    return res[:, 0].copy(), res[:, 1].copy(), used & (res[:, 2] != 0.0)


def _one_ring(V: np.ndarray, F: np.ndarray):
    """The one-ring operators of Meyer et al., vectorised: per point (n rows)

    * ``LV`` (n, 3): the cotangent Laplacian of the points, Σ_j ½(cot α + cot β)(p_j − p_i),
    * ``area`` (n,): the mixed Voronoi area,
    * ``defect`` (n,): the angle defect 2π − Σ θ (2π at unreferenced points),
    * ``normals`` (n, 3): the unit area-weighted normals (``topology.vertex_normals``).

    libigl's formulas (``cotmatrix_entries``, ``massmatrix`` Voronoi, ``internal_angles``,
    ``gaussian_curvature``) in the same order of operations: the cotangents and the
    areas are libigl's bits, the angles within an ulp (numpy's arctan), the Laplacian
    summed as differences p_j − p_i (libigl's ``L @ V`` sums L_ij p_j with L_ii p_i
    and cancels: where the ring is nearly flat it loses digits the difference keeps).
    Per-corner terms by blocks of triangles, summed by ``np.bincount``: 5-8× less
    time than libigl's sparse matrices."""
    n, m = len(V), len(F)
    Pt = np.ascontiguousarray(V.T)
    Tt = np.ascontiguousarray(F.T)
    w_lap = np.empty((3, 3, m))     # (axis, corner, triangle)
    w_area = np.empty((3, m))       # (corner, triangle): libigl's triplet order
    w_ang = np.empty((m, 3))        # (triangle, corner): gaussian_curvature's loop order
    with np.errstate(invalid="ignore", divide="ignore"):
        for lo in range(0, m, _NORMAL_CHUNK):
            hi = min(m, lo + _NORMAL_CHUNK)
            X = np.take(Pt, Tt[:, lo:hi], axis=1)                     # (axis, corner, triangle)
            e = [X[:, (k + 1) % 3] - X[:, k] for k in range(3)]      # edge leaving corner k
            l2 = [(e[k][0] * e[k][0] + e[k][1] * e[k][1]) + e[k][2] * e[k][2] for k in (1, 2, 0)]
            ln = [np.sqrt(x) for x in l2]                           # ln[k]: the side opposite corner k
            # doubled area by Kahan's Heron formula on the sorted sides a ≥ b ≥ c
            a = np.maximum(np.maximum(ln[0], ln[1]), ln[2])
            c = np.minimum(np.minimum(ln[0], ln[1]), ln[2])
            b = np.maximum(np.minimum(ln[0], ln[1]), np.minimum(np.maximum(ln[0], ln[1]), ln[2]))
            dbl = 2.0 * 0.25 * np.sqrt((a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c)))
            dbl[dbl != dbl] = 0.0
            cot = [(l2[(k + 1) % 3] + l2[(k + 2) % 3] - l2[k]) / dbl / 4.0 for k in range(3)]
            for k in range(3):        # Σ over the corner's two edges of cot · (p_j − p_i)
                k1, k2 = (k + 1) % 3, (k + 2) % 3
                for ax in range(3):
                    np.add(cot[k1] * -e[k2][ax], cot[k2] * e[k][ax], out=w_lap[ax, k, lo:hi])
            # mixed Voronoi area of each corner (libigl's massmatrix_intrinsic)
            cs = [(ln[(k + 2) % 3] ** 2 + ln[(k + 1) % 3] ** 2 - ln[k] ** 2) / (ln[(k + 1) % 3] * ln[(k + 2) % 3] * 2.0)
                  for k in range(3)]
            bc = [cs[k] * ln[k] for k in range(3)]
            tot = bc[0] + (bc[1] + bc[2])
            half = dbl * 0.5
            part = [(bc[k] / tot) * half for k in range(3)]
            quad = [(part[(k + 1) % 3] + part[(k + 2) % 3]) * 0.5 for k in range(3)]
            big, small = 0.25 * dbl, 0.125 * dbl
            for j in range(3):        # an obtuse corner j: half the triangle to it, a quarter to the others
                obt = cs[j] < 0
                for k in range(3):
                    quad[k] = np.where(obt, big if k == j else small, quad[k])
            for k in range(3):
                w_area[k, lo:hi] = quad[k]
            # interior angles, 2 atan(|â − b̂| / |â + b̂|) of the unit edges at the corner
            for k in range(3):
                k1, k2 = (k + 1) % 3, (k + 2) % 3
                ua = [e[k][ax] / ln[k2] for ax in range(3)]
                ub = [-e[k2][ax] / ln[k1] for ax in range(3)]
                dm = [ua[ax] - ub[ax] for ax in range(3)]
                dp = [ua[ax] + ub[ax] for ax in range(3)]
                num = np.sqrt((dm[0] * dm[0] + dm[1] * dm[1]) + dm[2] * dm[2])
                den = np.sqrt((dp[0] * dp[0] + dp[1] * dp[1]) + dp[2] * dp[2])
                w_ang[lo:hi, k] = 2.0 * np.arctan(num / den)
    idx = Tt.reshape(-1)                                             # corner-major
    LV = np.empty((n, 3))
    for ax in range(3):
        LV[:, ax] = np.bincount(idx, w_lap[ax].reshape(-1), n)
    area = np.bincount(idx, w_area.reshape(-1), n)
    # 2π first, then the angles subtracted triangle by triangle: libigl's order
    w_ang *= -1.0
    defect = np.bincount(np.concatenate([np.arange(n), F.reshape(-1)]),
                         np.concatenate([np.full(n, 2.0 * np.pi), w_ang.reshape(-1)]), n)
    from ..kernels import topology

    return LV, area, defect, topology.vertex_normals(V, F)


def _angle_defect_curvature(V: np.ndarray, F: np.ndarray, ring=None):
    """(K, area): Gaussian curvature as the angle defect over the mixed Voronoi area
    (libigl's formulas), and that area (NaN where not positive: K is then NaN, not a
    curvature; so at unreferenced points)."""
    _LV, area, defect, _nrm = ring if ring is not None else _one_ring(V, F)
    area = np.where(area > 0, area, np.nan)
    return defect / area, area


def _discrete_curvatures(V: np.ndarray, F: np.ndarray):
    """(κ_max, κ_min, K) from the discrete operators of Meyer et al.: the cotangent
    mean-curvature normal and the angle defect, both over the mixed Voronoi area."""
    ring = _one_ring(V, F)
    LV, _area, _defect, nrm = ring
    K, area = _angle_defect_curvature(V, F, ring)
    hn = -LV / (2.0 * area[:, None])                      # = H n (outward n: positive on a sphere)
    H = np.sign(np.einsum("ij,ij->i", hn, nrm)) * np.linalg.norm(hn, axis=1)
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root, K


def _boundary_points(n: int, F: np.ndarray, edges, watertight: bool) -> np.ndarray:
    """(n,) bool: the points on a boundary edge (none where the triangles are known
    watertight; else from the edge table, built here when not given)."""
    bnd = np.zeros(n, bool)
    if not watertight:
        from ..kernels import topology

        bnd[(edges if edges is not None else topology.edge_info(F)).boundary.ravel()] = True
    return bnd


CURVATURE_METHODS = ("quadric", "libigl", "discrete")


def curvature(points: np.ndarray, triangles: np.ndarray, kind: str = "mean", *,
              absolute: bool = False, radius: int = 5, smooth_iterations: int = 0,
              method: str = "quadric", edges=None, watertight: bool = False) -> np.ndarray:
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
    the angle defect divided by the mixed Voronoi area (libigl's formulas, numpy), with κ_max κ_min on
    boundary vertices where the angle defect is not a curvature, and vertices where
    the fit is singular (too few or degenerate neighbours) are filled from their
    neighbours.  Signs follow the triangles' orientation: positive where the surface
    bends away from its normal (a sphere with outward normals has mean curvature
    +1/R).  Units: 1/length (gaussian: 1/length²).  ``method="discrete"``: the
    one-ring operators of Meyer et al. (cotangent mean-curvature normal, angle
    defect; κ = H ± √(H² − K); vectorised numpy, libigl's formulas) — noisier on irregular meshes; boundary vertices are
    filled from their neighbours.  ``edges``: the triangles' edge table
    (``topology.edge_info``) when it is already known, e.g. from the input check
    (saves building the vertex graph and the boundary again; the same result);
    ``watertight``: the caller knows every edge of the triangles in two of them, once
    each way (``topology.is_watertight``: no boundary, and the vertex graph is the
    half-edges; the same result, cheaper).
    """
    if kind not in CURVATURE_KINDS:
        raise InputError(f"unknown curvature kind {kind!r}", hint="one of " + ", ".join(CURVATURE_KINDS))
    if not 1 <= radius <= MAX_RADIUS:
        raise InputError(f"curvature radius {radius}: use 1 to {MAX_RADIUS} (rings ≈ average edge lengths)")
    if not 0 <= smooth_iterations <= MAX_SMOOTH_ITERATIONS:
        raise InputError(f"curvature smoothing {smooth_iterations}: use 0 to {MAX_SMOOTH_ITERATIONS} passes")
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
        return _quadric_curvatures(V, F, int(radius), edges=edges, watertight=watertight)

    if method == "discrete":
        kmax, kmin, gauss = _discrete_curvatures(V, F)
    elif kind != "gaussian":
        kmax, kmin, fit_ok = fit()
    if kind == "gaussian" and method == "discrete":
        val = gauss
    elif kind == "gaussian":
        val, _area = _angle_defect_curvature(V, F)
        bnd = _boundary_points(n, F, edges, watertight)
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
        valid &= ~_boundary_points(n, F, edges, watertight)
    if fit_ok is not None:
        valid &= fit_ok
    val = fill_invalid(n, F, np.where(valid, val, 0.0), valid)
    val[~used] = 0.0
    if absolute:
        val = np.abs(val)
    if smooth_iterations:
        val = smooth_point_field(n, F, val, smooth_iterations, 0.5)
    return val


def surface_curvature(surface, kind: str = "mean", name: str | None = None, absolute: bool = False,
                      radius: int = 5, smooth_iterations: int = 0, method: str = "quadric"):
    """A copy of ``surface`` with the curvature in point array ``name`` (default: the kind)."""
    from ..validate import SurfaceFacts

    out = surface.copy()
    # the edge table and watertightness of the input check, when it ran (read only:
    # nothing computed here)
    cache = SurfaceFacts.of(surface)._cache
    edges = cache.get("edges")
    out.point_data[name or f"{kind}_curvature"] = curvature(
        out.points, out.triangles, kind, absolute=absolute, radius=radius, smooth_iterations=smooth_iterations,
        method=method, edges=edges, watertight=cache.get("watertight") is True)
    return out
