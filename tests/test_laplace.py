"""Laplace–Beltrami solver: linear precision, Neumann/Dirichlet, regions, caching, robustness."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import Delaunay

from cardiomesh_cli.kernels import laplace
from cardiomesh_cli.kernels.laplace import LaplaceBeltrami, cotangent_laplacian, harmonic_extension


def _patch(n=600, seed=0, squash=1.0):
    rng = np.random.default_rng(seed)
    xy = rng.random((n, 2))
    xy = np.vstack([xy, [[0, 0], [1, 0], [1, 1], [0, 1]]])
    tris = Delaunay(xy).simplices.astype(np.int64)
    pts = np.c_[xy[:, 0], xy[:, 1] * squash, np.zeros(len(xy))]
    return pts, tris


def _boundary_vertices(tris):
    from cardiomesh_cli.kernels.topology import edge_info

    info = edge_info(tris)
    return np.unique(info.boundary)


def _linear(p):
    return np.c_[2 * p[:, 0] - 3 * p[:, 1] + 1, p[:, 0] + 0.5 * p[:, 1]]


def test_linear_function_reproduced_on_flat_patch():
    pts, tris = _patch()
    b = _boundary_vertices(tris)
    u = LaplaceBeltrami(pts, tris).solve(b, _linear(pts[b]))
    assert u.shape == (len(pts), 2)
    assert np.abs(u - _linear(pts)).max() < 1e-9


def test_linear_precision_on_obtuse_squashed_patch():
    # squash y by 20: nearly every triangle is obtuse; the plain cotangent matrix
    # has negative weights there, the intrinsic Delaunay one does not
    pts, tris = _patch(squash=0.05)
    b = _boundary_vertices(tris)
    f = 2 * pts[:, 0] - 30 * pts[:, 1]
    u = LaplaceBeltrami(pts, tris).solve(b, f[b])
    assert np.abs(u - f).max() < 1e-8
    K_plain, _ = cotangent_laplacian(pts, tris, robust=False)
    K_rob, _ = cotangent_laplacian(pts, tris, robust=True)
    from cardiomesh_cli.kernels.topology import edge_info

    bedges = {tuple(e) for e in edge_info(tris).boundary.tolist()}

    def positive_offdiag(K):
        K = K.tocoo()
        m = (K.row < K.col) & (K.data > 1e-12)
        return {(int(i), int(j)) for i, j in zip(K.row[m], K.col[m])}

    plain, rob = positive_offdiag(K_plain), positive_offdiag(K_rob)
    assert len(plain - bedges) > 50        # plain: many interior edges with negative cot weight
    assert not (rob - bedges)              # intrinsic Delaunay: none inside (boundary edges cannot flip)


def test_collapsed_triangle_plain_cot_nan_robust_finite():
    pts, tris = _patch(200)
    a, b, c = tris[0]
    m = len(pts)
    pts = np.vstack([pts, pts[a]])  # coincident copy of a: triangles (a, b, m) collapse
    tris = np.vstack([tris[1:], [[m, b, c], [a, b, m], [a, m, c]]])
    K_plain, _ = cotangent_laplacian(pts, tris, robust=False)
    assert not np.all(np.isfinite(K_plain.data))
    bd = _boundary_vertices(tris)
    f = 3 * pts[:, 0] + pts[:, 1]
    u = harmonic_extension(pts, tris, bd, f[bd])
    assert np.all(np.isfinite(u))
    assert np.abs(u - f).max() < 1e-8
    assert u[m] == u[a]


def test_neumann_on_free_sides_of_a_strip():
    # Dirichlet 0 at x=0 and 1 at x=1, Neumann on y=0 and y=1: the solution is x
    pts, tris = _patch(800, seed=3)
    left = np.flatnonzero(pts[:, 0] < 1e-12)
    right = np.flatnonzero(pts[:, 0] > 1 - 1e-12)
    ids = np.concatenate([left, right])
    vals = np.concatenate([np.zeros(len(left)), np.ones(len(right))])
    u = LaplaceBeltrami(pts, tris).solve(ids, vals)
    assert np.abs(u - pts[:, 0]).max() < 1e-9
    # Dirichlet values really imposed
    assert np.array_equal(u[ids], vals)


def test_vector_rhs_uses_one_factorisation(monkeypatch):
    calls = []
    orig = laplace._cholesky
    monkeypatch.setattr(laplace, "_cholesky", lambda n, *a: calls.append(n) or orig(n, *a))
    pts, tris = _patch(300)
    b = _boundary_vertices(tris)
    lb = LaplaceBeltrami(pts, tris)
    u3 = lb.solve(b, pts[b])                 # 3 components
    u1 = lb.solve(b[::-1], pts[b[::-1], 0])  # same set, other order, scalar
    assert len(calls) == 1
    assert np.allclose(u3, pts, atol=1e-9)
    assert np.allclose(u1, pts[:, 0], atol=1e-9)
    lb.solve(b[:2], pts[b[:2]])              # a new Dirichlet set factors again
    assert len(calls) == 2


def test_region_keeps_outside_zero_and_neumann_at_region_border():
    pts, tris = _patch(800, seed=5)
    region = pts[:, 0] <= 0.6
    left = np.flatnonzero(pts[:, 0] < 1e-12)
    bottom = np.flatnonzero((pts[:, 1] < 1e-12) & region)
    # constant Dirichlet on left: harmonic = constant in the region
    u = LaplaceBeltrami(pts, tris).solve(left, np.full(len(left), 2.0), region=region)
    dom = np.unique(tris[region[tris].all(1)])
    assert np.allclose(u[dom], 2.0)
    outside = np.setdiff1d(np.arange(len(pts)), dom)
    assert np.all(u[outside] == 0)
    del bottom


def test_component_without_dirichlet_stays_zero():
    pts, tris = _patch(100)
    pts2 = pts + [5.0, 0, 0]
    P = np.vstack([pts, pts2])
    T = np.vstack([tris, tris + len(pts)])
    b = _boundary_vertices(tris)
    lb = LaplaceBeltrami(P, T)
    u = lb.solve(b, pts[b, 0])
    assert np.allclose(u[: len(pts)], pts[:, 0], atol=1e-9)
    assert np.all(u[len(pts):] == 0)
    assert len(lb.unconstrained) == len(pts)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(-5, 5), st.floats(-5, 5))
def test_maximum_principle_on_a_curved_surface(seed, a, c):
    # a bumpy height field: harmonic values lie within the range of the data
    pts, tris = _patch(200, seed=seed)
    pts[:, 2] = 0.3 * np.sin(4 * pts[:, 0]) * np.cos(3 * pts[:, 1])
    b = _boundary_vertices(tris)
    f = a * pts[b, 0] + c * np.sin(6 * pts[b, 1])
    u = LaplaceBeltrami(pts, tris).solve(b, f)
    tol = 1e-9 * (1 + np.abs(f).max())
    assert u.min() >= f.min() - tol and u.max() <= f.max() + tol


def test_bad_arguments():
    pts, tris = _patch(50)
    lb = LaplaceBeltrami(pts, tris)
    with pytest.raises(ValueError):
        lb.solve([], [])
    with pytest.raises(ValueError):
        lb.solve([0], [np.nan])


def _curved_problem():
    pts, tris = _patch(3000, seed=11, squash=0.3)          # obtuse triangles: intrinsic-Delaunay flips
    pts[:, 2] = 0.2 * np.sin(3 * pts[:, 0]) * np.cos(2 * pts[:, 1])  # curved
    # Dirichlet on a strip at x≈0, a strip at x≈1 and a few interior points; Neumann elsewhere
    b = np.flatnonzero((pts[:, 0] < 0.03) | (pts[:, 0] > 0.97) | (np.arange(len(pts)) % 97 == 0))
    vals = np.c_[np.sin(7 * pts[b, 0]), pts[b, 1] ** 2, pts[b, 0] * pts[b, 1]]
    return pts, tris, b, vals


def _reference_solve(pts, tris, b, vals):
    """The same Dirichlet problem by scipy: K from cotangent_laplacian, eliminated, spsolve."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    K = cotangent_laplacian(pts, tris)[0].tocsr()
    free = np.setdiff1d(np.arange(len(pts)), b)
    x = np.zeros((len(pts), vals.shape[1]))
    x[b] = vals
    rhs = -(K[free][:, b] @ vals)
    x[free] = spsolve(sp.csc_matrix(K[free][:, free]), rhs).reshape(len(free), -1)
    return x


def test_cholmod_solve_matches_an_independent_direct_solve():
    """The CHOLMOD solve (Dirichlet elimination from the edge list) equals scipy's
    SuperLU on K assembled as a matrix and eliminated by slicing."""
    pts, tris, b, vals = _curved_problem()
    u = LaplaceBeltrami(pts, tris).solve(b, vals)
    ref = _reference_solve(pts, tris, b, vals)
    assert np.abs(u - ref).max() < 1e-12 * np.abs(ref).max()
    assert np.array_equal(u[b], vals)


@pytest.mark.parametrize("failure", ["import", "not positive definite"])
def test_solver_falls_back_to_libigl(monkeypatch, failure):
    """Without cvxopt, or when CHOLMOD reports the matrix not positive definite,
    libigl's Cholesky solves the same system."""
    import builtins

    import cvxopt.cholmod

    pts, tris, b, vals = _curved_problem()
    direct = LaplaceBeltrami(pts, tris).solve(b, vals)
    used = []
    orig = laplace._fallback_solver
    monkeypatch.setattr(laplace, "_fallback_solver", lambda *a: used.append(1) or orig(*a))
    if failure == "import":
        real_import = builtins.__import__

        def no_cvxopt(name, *a, **k):
            if name.startswith("cvxopt"):
                raise ImportError(name)
            return real_import(name, *a, **k)

        monkeypatch.setattr(builtins, "__import__", no_cvxopt)
    else:
        def not_pd(*a, **k):
            raise ArithmeticError("not positive definite")

        monkeypatch.setattr(cvxopt.cholmod, "numeric", not_pd)
    u = LaplaceBeltrami(pts, tris).solve(b, vals)
    assert used == [1]
    assert np.abs(u - direct).max() < 1e-11 * np.abs(direct).max()


def _libigl_K(P, T):
    import igl
    import scipy.sparse as sp

    return sp.csr_matrix(-igl.intrinsic_delaunay_cotmatrix(P, T)[0])


@pytest.mark.parametrize("squash", [1.0, 0.05])
def test_vectorised_intrinsic_delaunay_equals_libigl(squash):
    """A Delaunay patch lifted onto a bumpy height field, and squashed into needles
    (many negative plain weights: flips needed): the vectorised flips give libigl's matrix."""
    import igl

    pts, tris = _patch(n=400, seed=4)
    pts[:, 2] = 0.3 * np.sin(6 * pts[:, 0]) * np.cos(5 * pts[:, 1])
    pts[:, 1] *= squash
    if squash < 1:
        plain = igl.cotmatrix(pts, tris).tocoo()
        assert ((plain.row != plain.col) & (plain.data < -1e-9)).sum() > 10  # negative weights
    assert laplace._intrinsic_delaunay_edges(pts, tris) is not None  # the vectorised path ran
    K, _ = cotangent_laplacian(pts, tris)
    ref = _libigl_K(pts, tris)
    assert abs(K - ref).max() <= 1e-9 * abs(ref).max()


def test_non_manifold_fin_uses_the_libigl_fallback():
    """An edge in three triangles: the vectorised algorithm declines, libigl's runs,
    and the matrix is symmetric with zero row sums."""
    P = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]])
    T = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert laplace._intrinsic_delaunay_edges(P, T) is None
    K, _ = cotangent_laplacian(P, T)
    K = K.toarray()
    assert np.allclose(K, K.T) and np.allclose(K.sum(1), 0, atol=1e-12)
    assert np.allclose(K, _libigl_K(P, T).toarray())


def test_singular_system_is_a_mesh_error():
    """A matrix no factorisation accepts (a vertex with zero total weight) gives a
    one-line mesh error, not an internal error."""
    from cardiomesh_cli.errors import MeshError

    with pytest.raises(MeshError, match="singular"):
        laplace._cholesky(3, np.array([1]), np.array([0]), np.array([-1.0]), np.array([1.0, 1.0, 0.0]))


def _tet_grid(k=9, seed=1):
    """Delaunay tetrahedra of a jittered k³ grid in an elongated box."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(float)
    pts = (g + 0.3 * rng.random(g.shape)) * [2.0, 1.0, 0.5]
    return pts, Delaunay(pts).simplices.astype(np.int64)


def test_nested_dissection_is_a_permutation_and_gives_the_default_ordering_solution(monkeypatch):
    from cardiomesh_cli.algorithms.fibers import TetLaplace
    from cardiomesh_cli.kernels.ordering import geometric_nested_dissection

    pts, tets = _tet_grid()
    n = len(pts)
    K = TetLaplace(pts, tets).K.tocoo()
    low = K.row > K.col
    for levels in (None, 0, 1, 3, 20):
        perm = geometric_nested_dissection(pts, K.row[low], K.col[low], levels)
        assert perm.dtype == np.int64 and np.array_equal(np.sort(perm), np.arange(n))
    assert len(geometric_nested_dissection(pts[:0], [], [])) == 0
    # the same solution as CHOLMOD's AMD ordering, through _cholesky(points=) and TetLaplace
    fixed = np.flatnonzero((pts[:, 0] < 0.5) | (pts[:, 0] > 15.5))
    vals = np.sin(pts[fixed, 1]) + pts[fixed, 2]
    ref = TetLaplace(pts, tets).solve(fixed, vals)
    monkeypatch.setattr(laplace, "ND_MIN_UNKNOWNS", 0)
    lap = TetLaplace(pts, tets)
    got = lap.solve(fixed, vals)
    assert lap._order is not None
    assert np.abs(got - ref).max() < 1e-12
    free = np.setdiff1d(np.arange(n), fixed)
    Kf = TetLaplace(pts, tets).K[free][:, free].tocoo()
    lo = Kf.row > Kf.col
    b = np.random.default_rng(0).random((len(free), 2))
    args = (len(free), Kf.row[lo].astype(np.int64), Kf.col[lo].astype(np.int64), Kf.data[lo], Kf.tocsr().diagonal())
    x_nd = laplace._cholesky(*args, points=pts[free])(b)
    monkeypatch.setattr(laplace, "ND_MIN_UNKNOWNS", 10**9)
    x_amd = laplace._cholesky(*args, points=pts[free])(b)
    assert np.abs(x_nd - x_amd).max() < 1e-12 * max(1.0, np.abs(x_amd).max())


def test_nested_dissection_separators_split_the_graph():
    """Every edge joins a dissection-tree node to itself or to an ancestor (so the
    elimination of a part never fills into a part beside it), on every level count."""
    from cardiomesh_cli.algorithms.fibers import TetLaplace
    from cardiomesh_cli.kernels.ordering import _dissection

    pts, tets = _tet_grid(8)
    K = TetLaplace(pts, tets).K.tocoo()
    low = K.row > K.col
    r, c = K.row[low], K.col[low]
    for levels in (1, 2, 4, 6):
        part, depth, _ = _dissection(pts, r, c, levels)
        if levels == 1:   # a thin separator: most vertices stay in the halves
            assert np.sum(depth == 1) > 0.8 * len(pts)
        da, db = depth[r], depth[c]
        a_up = da <= db                      # a is the shallower end
        ds, dd = np.where(a_up, da, db), np.where(a_up, db, da)
        ps, pd = np.where(a_up, part[r], part[c]), np.where(a_up, part[c], part[r])
        assert np.all((pd >> (dd - ds)) == ps)


def test_a_given_ordering_is_used_alone_and_cholmod_options_are_restored():
    from cvxopt import cholmod

    pts, tets = _tet_grid(6)
    from cardiomesh_cli.algorithms.fibers import TetLaplace

    K = TetLaplace(pts, tets).K.tocoo()
    lo = K.row > K.col
    n = len(pts)
    args = (n, K.row[lo].astype(np.int64), K.col[lo].astype(np.int64), K.data[lo] * 0.5, K.diagonal() + 1.0)
    b = np.random.default_rng(2).random((n, 1))
    x_amd = laplace._cholesky(*args)(b)
    assert "nmethods" not in cholmod.options
    x_rev = laplace._cholesky(*args, perm=np.arange(n)[::-1].copy())(b)
    assert "nmethods" not in cholmod.options
    cholmod.options["nmethods"] = 2
    try:
        x_nd = laplace._cholesky(*args, perm=np.arange(n))(b)
        assert cholmod.options["nmethods"] == 2
    finally:
        cholmod.options.pop("nmethods")
    assert np.abs(x_rev - x_amd).max() < 1e-12 and np.abs(x_nd - x_amd).max() < 1e-12
