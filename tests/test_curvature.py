"""The vectorised quadric-fit curvature (``curvature(..., method="quadric")``, the default)
against analytic surfaces, libigl's ``principal_curvature`` (``method="libigl"``), the
orientation, rigid motions and awkward meshes.

Tolerances are stated per test; "exact" values are computed from the surface
equations, and every analytic test also asserts that the new fit is at least as
accurate as libigl's (same ``radius``) on the same mesh.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli.algorithms.curvature import curvature

from conftest import DATA  # noqa: E402  (the session's generated sample data)


# --------------------------------------------------------------------------- analytic surfaces

def icosphere(r: float, nsub: int):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub)
    return np.asarray(s.points, float), np.asarray(s.regular_faces, np.int64)


ABC = (10.0, 7.0, 5.0)


def ellipsoid(abc=ABC, nsub: int = 5):
    """Icosphere points pushed radially onto x²/a² + y²/b² + z²/c² = 1 (outward)."""
    P, F = icosphere(1.0, nsub)
    return P / np.linalg.norm(P, axis=1, keepdims=True) * np.asarray(abc), F


def ellipsoid_exact(P, abc=ABC):
    """(κ_max, κ_min, H, K) of the ellipsoid at P, outward normal (convex: positive),
    from the implicit function f = Σ x²/a² − 1: with g = ∇f and the diagonal Hessian
    D, H = (|g|² tr D − gᵀDg) / (2|g|³) and K = gᵀ adj(D) g / |g|⁴."""
    a2 = np.asarray(abc, float) ** 2
    g = 2.0 * P / a2
    d = 2.0 / a2
    gn = np.linalg.norm(g, axis=1)
    H = (gn ** 2 * d.sum() - (g * g) @ d) / (2.0 * gn ** 3)
    K = (g * g) @ np.array([d[1] * d[2], d[0] * d[2], d[0] * d[1]]) / gn ** 4
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root, H, K


def torus(R=10.0, r=3.0, nu=240, nv=80):
    """Structured torus around z, outward normals."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    P = np.stack([(R + r * np.cos(W)) * np.cos(U), (R + r * np.cos(W)) * np.sin(U), r * np.sin(W)], -1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    return P.reshape(-1, 3), np.vstack([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def torus_exact(P, R=10.0, r=3.0):
    """κ = 1/r around the tube and cos v / (R + r cos v) along it (v: angle from the outer equator)."""
    cosv = (np.hypot(P[:, 0], P[:, 1]) - R) / r
    k1, k2 = np.full(len(P), 1.0 / r), cosv / (R + r * cosv)
    return np.maximum(k1, k2), np.minimum(k1, k2), 0.5 * (k1 + k2), k1 * k2


def _tube(r=5.0, length=40.0, nu=64, nv=80):
    from conftest import tube

    return tube(r, length, nu, nv)


def _errors(P, F, exact_max, exact_min, method):
    kmax = curvature(P, F, "max", method=method)
    kmin = curvature(P, F, "min", method=method)
    mean = curvature(P, F, "mean", method=method)
    return (np.abs(kmax - exact_max), np.abs(kmin - exact_min), np.abs(mean - 0.5 * (exact_max + exact_min)))


def test_sphere_principal_mean_gaussian_and_not_worse_than_libigl():
    P, F = icosphere(10.0, 4)
    new = _errors(P, F, 0.1, 0.1, "quadric")
    old = _errors(P, F, 0.1, 0.1, "libigl")
    for e_new, e_old in zip(new, old):
        assert e_new.max() < 0.002                       # 2 % of 1/R (libigl: 3.1 %)
        assert e_new.max() <= e_old.max() and np.median(e_new) <= np.median(e_old)
    assert np.allclose(curvature(P, F, "gaussian"), 0.01, rtol=0.04)


def test_cylinder_principal_curvatures_and_boundary():
    r = 5.0
    P, F = _tube(r)
    inner = (P[:, 2] > 8) & (P[:, 2] < 32)              # away from the open ends
    new = [e[inner] for e in _errors(P, F, 1 / r, 0.0, "quadric")]
    old = [e[inner] for e in _errors(P, F, 1 / r, 0.0, "libigl")]
    assert new[0].max() < 0.03 / r                      # κ_max within 3 % (libigl: 5 %)
    assert new[1].max() < 0.006 / r                     # κ_min = 0 within 0.6 % of 1/r
    for e_new, e_old in zip(new, old):
        assert e_new.max() <= e_old.max()
    for kind in ("mean", "max", "min", "gaussian"):      # the open ends stay finite
        assert np.all(np.isfinite(curvature(P, F, kind)))
    end = P[:, 2] < 1e-9
    assert np.allclose(curvature(P, F, "max")[end], 1 / r, rtol=0.25)


def test_ellipsoid_against_the_exact_curvatures():
    P, F = ellipsoid()
    kmax, kmin, H, K = ellipsoid_exact(P)
    new = _errors(P, F, kmax, kmin, "quadric")
    old = _errors(P, F, kmax, kmin, "libigl")
    for e_new, e_old in zip(new, old):
        assert e_new.max() <= e_old.max() and np.median(e_new) <= np.median(e_old)
    assert new[0].max() < 0.004 and new[1].max() < 0.002 and new[2].max() < 0.0025
    # relative to the local curvature: within 2 % everywhere
    assert np.all(new[0] <= 0.02 * kmax) and np.all(new[1] <= 0.02 * kmin)
    # Gaussian: angle defect / mixed area on a closed surface (measured: ≤ 3.3 %)
    assert np.allclose(curvature(P, F, "gaussian"), K, rtol=0.04)


def test_torus_saddle_and_convex_parts():
    P, F = torus()
    kmax, kmin, H, K = torus_exact(P)
    new = _errors(P, F, kmax, kmin, "quadric")
    old = _errors(P, F, kmax, kmin, "libigl")
    for e_new, e_old in zip(new, old):
        assert e_new.max() <= e_old.max()
    assert new[0].max() < 0.007 and new[1].max() < 0.0025 and new[2].max() < 0.0035
    mean = curvature(P, F, "mean")
    outer, inner = np.hypot(P[:, 0], P[:, 1]) > 12.9, np.hypot(P[:, 0], P[:, 1]) < 7.1
    assert np.all(curvature(P, F, "min")[inner] < 0)     # saddle on the inner side
    assert np.all(mean[outer] > 0)
    assert np.allclose(curvature(P, F, "gaussian"), K, atol=3e-3 / 9)


# --------------------------------------------------------------------------- orientation, rigid motions

@pytest.mark.parametrize("make", [lambda: icosphere(10.0, 3), lambda: ellipsoid(nsub=4), lambda: torus(nu=120, nv=40)])
def test_orientation_flips_the_sign(make):
    P, F = make()
    Fr = F[:, ::-1].copy()
    assert np.allclose(curvature(P, Fr, "mean"), -curvature(P, F, "mean"), atol=1e-12)
    assert np.allclose(curvature(P, Fr, "max"), -curvature(P, F, "min"), atol=1e-12)
    assert np.allclose(curvature(P, Fr, "min"), -curvature(P, F, "max"), atol=1e-12)
    assert np.allclose(curvature(P, Fr, "gaussian"), curvature(P, F, "gaussian"), rtol=1e-9)


def test_outward_sphere_is_positive():
    P, F = icosphere(2.0, 3)
    assert np.all(curvature(P, F, "mean") > 0) and np.all(curvature(P, F, "min") > 0)
    assert np.all(curvature(P, F, "mean", absolute=True) > 0)


_SMALL = ellipsoid(nsub=3)


@settings(max_examples=25, deadline=None)
@given(q=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: sum(x * x for x in v) > 1e-2),
       t=st.tuples(*[st.floats(-1e3, 1e3)] * 3), kind=st.sampled_from(["mean", "max", "min"]))
def test_invariant_under_rigid_motions(q, t, kind):
    a, b, c, d = np.asarray(q) / np.linalg.norm(q)
    Rm = np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                   [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                   [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])
    P, F = _SMALL
    ref = curvature(P, F, kind)
    moved = curvature(P @ Rm.T + np.asarray(t), F, kind)
    assert np.allclose(moved, ref, rtol=1e-7, atol=1e-9)


def test_scaling_scales_the_curvature():
    P, F = _SMALL
    assert np.allclose(curvature(3.0 * P, F, "mean"), curvature(P, F, "mean") / 3.0, rtol=1e-9)


# --------------------------------------------------------------------------- libigl agreement

def test_agrees_with_libigl_on_a_smooth_surface():
    """Same radius, same surface: both fit a quadric over the 5-ring, libigl with equal
    weights; the two differ by at most 4 % of the local κ_max (measured: ≤ 2.6 %)."""
    P, F = ellipsoid()
    kmax, _kmin, _H, _K = ellipsoid_exact(P)
    for kind in ("mean", "max", "min"):
        d = np.abs(curvature(P, F, kind) - curvature(P, F, kind, method="libigl"))
        assert np.all(d <= 0.04 * kmax), (kind, (d / kmax).max())


def test_radius_is_the_neighbourhood():
    P, F = icosphere(10.0, 4)
    for radius in (1, 2, 3, 8):
        k = curvature(P, F, "mean", radius=radius)
        assert np.all(np.isfinite(k)) and np.allclose(k, 0.1, rtol=0.05)
    # larger radius = more smoothing on a noisy sphere
    rng = np.random.default_rng(1)
    Q = P * (1.0 + rng.normal(0.0, 0.003, len(P)))[:, None]
    assert curvature(Q, F, "mean", radius=8).std() < curvature(Q, F, "mean", radius=2).std()


# --------------------------------------------------------------------------- awkward meshes

@pytest.mark.parametrize("name", ["biv_wall.vtp", "lv_ellipsoid_wall.vtp", "atrium_open.vtp",
                                  "lv_ellipsoid_endo_open.vtp", "whole_heart_template.vtp"])
def test_finite_on_sample_data(name):
    from cardiomesh_cli.io import read_mesh

    s = read_mesh(DATA / name)
    ks = {kind: curvature(s.points, s.triangles, kind) for kind in ("mean", "gaussian", "min", "max")}
    for k in ks.values():
        assert k.shape == (s.n_points,) and np.all(np.isfinite(k))
    assert np.all(ks["max"] >= ks["min"] - 1e-12)
    assert np.allclose(ks["mean"], 0.5 * (ks["max"] + ks["min"]))


def _needle_sphere(n_needles=40, seed=0):
    """An icosphere where some edges get a new vertex at 1 % of their length from one
    end: the two triangles on each such edge split into needles (aspect ~100)."""
    P, F = icosphere(10.0, 4)
    rng = np.random.default_rng(seed)
    P, F = list(P), F.copy()
    done = set()
    for t in rng.choice(len(F), n_needles, replace=False):
        a, b = F[t, 0], F[t, 1]
        if (a, b) in done or (b, a) in done:
            continue
        done.add((a, b))
        m = 0.99 * P[a] + 0.01 * P[b]
        P.append(m / np.linalg.norm(m) * 10.0)
        k = len(P) - 1
        out = []
        for f in F:
            fl = list(f)
            for s in range(3):
                if {fl[s], fl[(s + 1) % 3]} == {a, b}:
                    u, v, w = fl[s], fl[(s + 1) % 3], fl[(s + 2) % 3]
                    out += [[u, k, w], [k, v, w]]
                    break
            else:
                out.append(fl)
        F = np.asarray(out, np.int64)
    return np.asarray(P), F


def test_finite_with_needle_triangles():
    P, F = _needle_sphere()
    e = P[F] - P[np.roll(F, 1, axis=1)]
    lengths = np.linalg.norm(e, axis=2)
    assert (lengths.max(1) / lengths.min(1)).max() > 50           # there are needles
    for kind in ("mean", "max", "min", "gaussian"):
        k = curvature(P, F, kind)
        assert np.all(np.isfinite(k))
    k = curvature(P, F, "mean")
    assert np.allclose(k, 0.1, rtol=0.1)
    assert np.median(np.abs(k - 0.1)) < 0.003


def test_unfittable_vertices_are_filled_or_zero():
    """A lone triangle cannot be fitted (3 points, 5 unknowns); it gets no NaN, and an
    unreferenced vertex gets 0, as with libigl's bad-vertex list."""
    P, F = icosphere(10.0, 4)
    lone = np.array([[30.0, 0, 0], [31.0, 0, 0], [30.0, 1.0, 0]])
    P2 = np.vstack([P, lone, [[0.0, 0.0, 50.0]]])
    F2 = np.vstack([F, len(P) + np.array([[0, 1, 2]])])
    for method in ("quadric", "libigl"):
        k = curvature(P2, F2, "mean", method=method)
        assert np.all(np.isfinite(k)) and k[-1] == 0.0
        assert np.allclose(k[: len(P)], 0.1, rtol=0.05)
    # the lone triangle's vertices are flagged unfittable (the sphere's are not)
    from cardiomesh_cli.algorithms.curvature import _quadric_curvatures

    ok = _quadric_curvatures(P2, F2, 5)[2]
    assert not ok[len(P):len(P) + 3].any() and ok[:len(P)].all()


def test_unknown_method_and_radius():
    from cardiomesh_cli.errors import InputError

    P, F = icosphere(1.0, 2)
    with pytest.raises(InputError):
        curvature(P, F, "mean", method="jet")
    with pytest.raises(InputError):
        curvature(P, F, "mean", radius=0)


def test_cli_methods(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    src = DATA / "lv_ellipsoid_endo_closed.vtp"
    res = {}
    for method in ("quadric", "libigl", "discrete"):
        out = tmp_path / f"{method}.vtp"
        r = cli("curvature", src, "--method", method, "--name", "k", "-o", out)
        assert r.code == 0, r.err
        res[method] = read_mesh(out).point_data["k"]
    # a coarse mesh (the 5-ring reaches across the cavity): the two fits differ, still correlated
    assert np.corrcoef(res["quadric"], res["libigl"])[0, 1] > 0.9
    r = cli("curvature", src, "--method", "jet", "-o", tmp_path / "x.vtp")
    assert r.code == 2 and "--method" in r.err and "libigl" in r.err
    r = cli("curvature", "--help")
    assert "libigl" in r.out and "quadric" in r.out and "discrete" in r.out


# --------------------------------------------------------------------------- the fast paths == the plain ones

def _random_surface(data, extra_points: bool = True):
    """A small random triangle set: a perturbed icosphere's triangles (some removed,
    shuffled, a few made degenerate by a repeated corner), plus unreferenced points."""
    from hypothesis import strategies as hs

    P, F = icosphere(1.0, data.draw(hs.integers(0, 2)))
    rng = np.random.default_rng(data.draw(hs.integers(0, 2**32 - 1)))
    P = P + rng.normal(0.0, 0.05, P.shape)
    F = F[rng.random(len(F)) < data.draw(hs.floats(0.5, 1.0))]
    F = F[rng.permutation(len(F))].copy()
    if len(F) and data.draw(hs.booleans()):
        k = rng.integers(0, len(F))
        F[k, 2] = F[k, 0]
    if extra_points:
        P = np.vstack([P, rng.normal(0.0, 1.0, (data.draw(hs.integers(0, 3)), 3))])
    return P, F


def _walk_from_edge_table(F, n):
    """The walk as it was built: scipy's CSR of the edge table's edges both ways and
    the diagonal, duplicates summed, each row's entries 1 / (its count)."""
    from scipy.sparse import csr_matrix

    from cardiomesh_cli.kernels import topology

    e = topology.edge_info(F).edges
    d = np.arange(n)
    p = csr_matrix((np.ones(2 * len(e) + n), (np.concatenate([e[:, 1], d, e[:, 0]]),
                                              np.concatenate([e[:, 0], d, e[:, 1]]))), shape=(n, n))
    p.sum_duplicates()
    cnt = np.diff(p.indptr)
    p.data = np.repeat(1.0 / cnt, cnt)
    return p


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_blocked_normals_walk_and_diffusion_are_the_plain_ones(data):
    """The curvature kernel's in-place pieces give the bits of the straightforward
    ones: the angle-weighted normals of ``topology.vertex_normals``, the walk built
    from an edge table, ``P @ X`` repeated."""
    from cardiomesh_cli.algorithms import curvature as C
    from cardiomesh_cli.kernels import topology

    P, F = _random_surface(data)
    if len(F) == 0:
        return
    n = len(P)
    ref = topology.vertex_normals(P, F, "angle")
    out = np.full((n, 5), 7.0)
    C._angle_normals_into(P, F, out[:, 1:4], np.empty((n, 38)))
    assert np.array_equal(out[:, 1:4], ref) and np.all(out[:, [0, 4]] == 7.0)
    C._angle_normals_into(P, F, out[:, 1:4], np.empty((1, 1)))   # no room in the scratch
    assert np.array_equal(out[:, 1:4], ref)
    W0, W1 = C._qf_walk(F, n), C._qf_walk(F, n, topology.edge_info(F))
    ref = _walk_from_edge_table(F, n)
    for W in (W0, W1):
        for a in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(W, a), getattr(ref, a))
    assert W0.indices.dtype == W0.indptr.dtype == np.int32
    X = np.random.default_rng(0).normal(size=(n, 6))
    want = X
    for _ in range(3):
        want = ref @ want
    got = C._qf_diffuse(W1, X.copy(), np.empty_like(X), 3)
    assert np.array_equal(got, want)


@settings(max_examples=20, deadline=None)
@given(data=st.data(), kind=st.sampled_from(["mean", "gaussian", "max"]),
       method=st.sampled_from(["quadric", "discrete"]))
def test_curvature_with_a_known_edge_table_is_the_same(data, kind, method):
    from cardiomesh_cli.kernels import topology

    # (libigl's operators, of the discrete method and the angle defect, size their
    # output by the largest referenced point: no unreferenced points after it there)
    P, F = _random_surface(data, extra_points=method == "quadric" and kind != "gaussian")
    if len(F) == 0:
        return
    with np.errstate(all="ignore"):
        a = curvature(P, F, kind, method=method, radius=2)
        b = curvature(P, F, kind, method=method, radius=2, edges=topology.edge_info(F))
    assert np.array_equal(a, b, equal_nan=True)


def test_surface_curvature_reuses_the_input_checks_edges():
    """The command's input check leaves the edge table in ``validate.SurfaceFacts``;
    surface_curvature gives the same array with it as without."""
    from cardiomesh_cli.algorithms.curvature import surface_curvature
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.validate import SurfaceFacts

    P, F = ellipsoid(nsub=3)
    cold = surface_curvature(Surface(P.copy(), F.copy()), "max").point_data["max_curvature"]
    s = Surface(P, F)
    SurfaceFacts.of(s).edges   # what the "manifold" check computes
    assert "edges" in SurfaceFacts.of(s)._cache
    assert np.array_equal(surface_curvature(s, "max").point_data["max_curvature"], cold)


@pytest.mark.parametrize("kind,method", [("gaussian", "quadric"), ("mean", "discrete"), ("max", "discrete"),
                                         ("mean", "libigl"), ("min", "quadric")])
def test_unreferenced_points_after_the_last_used_one(kind, method):
    """libigl sizes some outputs by the largest referenced vertex: a file with unused points
    after it made gaussian and discrete fail with a ValueError (an internal error)."""
    from cardiomesh_cli.algorithms.curvature import curvature
    from cardiomesh_cli.samples import generate

    s = generate("lv-wall")
    P = np.vstack([s.points, [[100.0, 100.0, 100.0], [101.0, 100.0, 100.0]]])
    with_extra = curvature(P, s.triangles, kind, method=method)
    plain = curvature(s.points, s.triangles, kind, method=method)
    assert with_extra.shape == (len(P),)
    np.testing.assert_allclose(with_extra[:s.n_points], plain, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("make", [lambda: icosphere(1.0, 0), lambda: icosphere(3.0, 3), lambda: torus(nu=30, nv=12),
                                  lambda: ellipsoid(nsub=2)])
def test_walk_of_a_watertight_surface_from_its_half_edges(make):
    """Every edge of a watertight surface is two half-edges, one each way: the walk
    from the half-edges alone is the one from the edge table (same bits)."""
    from cardiomesh_cli.algorithms import curvature as C
    from cardiomesh_cli.kernels import topology

    P, F = make()
    F = F[np.random.default_rng(0).permutation(len(F))]
    assert topology.is_watertight(F)
    n = len(P) + 2                              # unreferenced points: rows of the diagonal alone
    ref = _walk_from_edge_table(F, n)
    for W in (C._qf_walk(F, n, watertight=True), C._qf_walk(F, n), C._qf_walk(F, n, topology.edge_info(F))):
        for a in ("indptr", "indices", "data"):
            assert np.array_equal(getattr(W, a), getattr(ref, a))
    assert np.array_equal(np.diff(ref.indptr)[-2:], [1, 1])
    for kind in ("mean", "gaussian"):
        for method in ("quadric", "discrete"):
            assert np.array_equal(curvature(P, F, kind, method=method, watertight=True),
                                  curvature(P, F, kind, method=method))


# --------------------------------------------------------------------------- the numpy one-ring == libigl's

def _libigl_discrete(V, F):
    """The discrete method as it was, from libigl's sparse operators: (κ_max, κ_min, K, L V)."""
    import igl

    from cardiomesh_cli.kernels import topology

    n = len(V)
    pad = lambda v: np.concatenate([np.asarray(v, float).ravel(), np.zeros(n - np.asarray(v).size)])
    area = pad(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal())
    area = np.where(area > 0, area, np.nan)
    K = pad(igl.gaussian_curvature(V, F)) / area
    LV = igl.cotmatrix(V, F) @ V
    hn = -LV / (2.0 * area[:, None])
    H = np.sign(np.einsum("ij,ij->i", hn, topology.vertex_normals(V, F))) * np.linalg.norm(hn, axis=1)
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root, K, LV


def _exact_laplacian(V, F):
    """Σ cot (p_j − p_i) of libigl's cotangents, summed in extended precision."""
    import igl

    C = igl.cotmatrix_entries(V, F).astype(np.longdouble)
    Vl = V.astype(np.longdouble)
    out = np.zeros((len(V), 3), np.longdouble)
    for ax in range(3):
        x = [Vl[F[:, k], ax] for k in range(3)]
        for k in range(3):
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            np.add.at(out[:, ax], F[:, k], C[:, k1] * (x[k2] - x[k]) + C[:, k2] * (x[k1] - x[k]))
    return out


@pytest.mark.parametrize("make", [lambda: torus(), lambda: ellipsoid(nsub=4), lambda: _needle_sphere(),
                                  lambda: _tube(), lambda: _jittered_sphere()])
def test_one_ring_operators_are_libigls(make):
    """The numpy one-ring (per-triangle cotangents, np.bincount sums) against libigl's
    cotmatrix, massmatrix and gaussian_curvature.  The Voronoi areas are libigl's bits;
    the angle defects within 1e-13 (numpy's arctan is within an ulp of libm's); the
    Laplacian is summed as differences p_j − p_i, so it is at least as close to the
    extended-precision sum as libigl's ``L @ V`` (which cancels L_ii p_i against
    Σ L_ij p_j) and within 1e-12 of that sum, relative, at every point."""
    import igl

    from cardiomesh_cli.algorithms import curvature as C

    P, F = make()
    LV, area, defect, nrm = C._one_ring(P, F)
    assert np.array_equal(area, igl.massmatrix(P, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal())
    assert np.abs(defect - igl.gaussian_curvature(P, F)).max() < 1e-13
    exact = _exact_laplacian(P, F)
    size = np.linalg.norm(exact.astype(float), axis=1)
    err_new = np.linalg.norm((LV - exact).astype(float), axis=1)
    err_old = np.linalg.norm((igl.cotmatrix(P, F) @ P - exact).astype(float), axis=1)
    assert np.all(err_new <= 1e-12 * size + 1e-15)
    assert err_new.max() <= err_old.max() and np.median(err_new) <= np.median(err_old)
    from cardiomesh_cli.kernels import topology

    assert np.array_equal(nrm, topology.vertex_normals(P, F))


def _jittered_sphere(seed=3):
    """An icosphere jittered along the surface by 25 % of an edge: irregular angles and valences."""
    P, F = icosphere(10.0, 4)
    rng = np.random.default_rng(seed)
    h = np.linalg.norm(P[F[:, 0]] - P[F[:, 1]], axis=1).mean()
    P = P + rng.normal(0.0, 0.25 * h, P.shape)
    return P / np.linalg.norm(P, axis=1, keepdims=True) * 10.0, F


@pytest.mark.parametrize("make", [lambda: torus(), lambda: ellipsoid(nsub=4), lambda: _jittered_sphere()])
def test_discrete_method_is_the_libigl_one(make):
    """``method="discrete"`` gives libigl's operators' curvatures to within 1e-11 of the
    field's largest value (measured: H ≤ 7.5e-13, K ≤ 4.3e-13, κ ≤ 2.7e-12): the
    differences are libigl's rounding in ``L @ V`` and an ulp of arctan.  κ_max, κ_min
    compared away from umbilics (there √(H² − K) amplifies any rounding)."""
    from cardiomesh_cli.algorithms import curvature as C

    P, F = make()
    kmax, kmin, K = C._discrete_curvatures(P, F)
    omax, omin, oK, _ = _libigl_discrete(P, F)
    H, oH = 0.5 * (kmax + kmin), 0.5 * (omax + omin)
    assert np.abs(H - oH).max() <= 1e-11 * np.abs(oH).max()
    assert np.abs(K - oK).max() <= 1e-11 * np.abs(oK).max()
    apart = (omax - omin) > 1e-2 * np.abs(oH).max()
    assert apart.any()
    for new, old in ((kmax, omax), (kmin, omin)):
        assert np.abs(new - old)[apart].max() <= 1e-11 * np.abs(old).max()
    # through curvature() (closed surfaces: every point valid, nothing filled)
    assert np.array_equal(curvature(P, F, "mean", method="discrete"), 0.5 * (kmax + kmin))
    assert np.array_equal(curvature(P, F, "gaussian", method="discrete"), K)
    assert np.array_equal(curvature(P, F, "max", method="discrete"), kmax)


def test_discrete_method_against_the_exact_torus():
    """The discrete operators on the torus: H and K within 2 % of the exact ones
    (measured), as libigl's were (same formulas)."""
    P, F = torus()
    kmax, kmin, H, K = torus_exact(P)
    h = curvature(P, F, "mean", method="discrete")
    g = curvature(P, F, "gaussian", method="discrete")
    _omax, _omin, oK, _ = _libigl_discrete(P, F)
    assert np.abs(h - H).max() < 0.02 * np.abs(H).max()
    assert np.abs(g - K).max() < 0.02 * np.abs(K).max()
    assert np.abs(g - oK).max() < 1e-12


def test_the_diffusion_kernel_without_scipy_sparse_import():
    """The quadric fit loads scipy.sparse's compiled csr_matvecs from its file alone
    (the package import is 0.06-0.18 s of a command): a fresh process computing the
    curvature has no scipy.sparse module, and gets the values of scipy's own kernel."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; sys.path.insert(0, {tests!r}); from test_curvature import icosphere; "
            "from cardiomesh_cli.algorithms.curvature import curvature; P, F = icosphere(10.0, 3); "
            "k = curvature(P, F, 'mean'); assert 'scipy.sparse' not in sys.modules, 'imported'; "
            "np.save({out!r}, k)")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        out = f"{d}/k.npy"
        r = subprocess.run([sys.executable, "-c", code.format(tests=str(Path(__file__).parent), out=out)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        P, F = icosphere(10.0, 3)
        assert np.array_equal(np.load(out), curvature(P, F, "mean"))


def test_the_loaded_kernel_is_scipys():
    from scipy.sparse import random as sprandom
    from scipy.sparse._sparsetools import csr_matvecs

    from cardiomesh_cli.algorithms.curvature import _csr_matvecs

    A = sprandom(300, 300, density=0.03, format="csr", random_state=1)
    X = np.random.default_rng(2).normal(size=(300, 7))
    Y1, Y2 = np.zeros_like(X), np.zeros_like(X)
    csr_matvecs(300, 300, 7, A.indptr, A.indices, A.data, X.ravel(), Y1.ravel())
    _csr_matvecs()(300, 300, 7, A.indptr, A.indices, A.data, X.ravel(), Y2.ravel())
    assert np.array_equal(Y1, Y2) and np.allclose(Y1, A @ X)


def test_a_changed_private_kernel_falls_back_to_scipys_product(monkeypatch):
    """scipy's ``csr_matvecs`` is private: a kernel that fails the load-time trial (another
    signature, or wrong sums) is not used; the diffusion then goes through ``A @ X``, and
    the curvature is the same."""
    import scipy.sparse  # noqa: F401 - loaded with its real kernel before the fake below

    from cardiomesh_cli.algorithms import curvature as C

    P, F = icosphere(10.0, 3)
    want = C.curvature(P, F, "mean")
    assert C._matvecs_works(C._csr_matvecs())

    def wrong_sums(n_row, n_col, k, indptr, indices, data, x, y):
        y += 1.0

    def other_signature(*args):
        raise TypeError("csr_matvecs() takes 9 arguments")

    for broken in (wrong_sums, other_signature):
        assert not C._matvecs_works(broken)
        monkeypatch.setattr(C, "_MATVECS", [])
        monkeypatch.setitem(__import__("sys").modules, "scipy.sparse._sparsetools",
                            type("M", (), {"csr_matvecs": staticmethod(broken)}))
        assert C._csr_matvecs() is None
        assert np.allclose(C.curvature(P, F, "mean"), want, rtol=1e-12, atol=1e-12)
    monkeypatch.setattr(C, "_MATVECS", [])


@pytest.mark.parametrize("workers", ["2", "3"])
def test_fits_split_over_processes_are_the_same(monkeypatch, workers):
    """Above ``FIT_SPLIT_POINTS`` vertices the fits run in forked processes, each on a
    share of the vertices: the same bits as in one process, and no share failed."""
    from cardiomesh_cli.algorithms import curvature as C
    from cardiomesh_cli.kernels import parallel

    P, F = _jittered_sphere()
    one = C._quadric_curvatures(P, F, 5)
    monkeypatch.setattr(C, "FIT_SPLIT_POINTS", 1000)
    monkeypatch.setenv("CARDIOMESH_THREADS", workers)
    assert C._fit_workers(len(P)) == int(workers)
    split = C._quadric_curvatures(P, F, 5, chunk=512)
    assert parallel.LAST_FAILED_SHARES == 0
    for a, b in zip(one, split):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("threads", ["2", "3"])
def test_diffusion_on_threads_and_the_walk_beside_the_moments_are_the_same(monkeypatch, threads):
    """Above ``DIFFUSE_SPLIT_POINTS`` vertices each diffusion step runs on row blocks, one
    thread each, and above ``WALK_THREAD_POINTS`` the walk is built on a thread while the
    moments are filled: the same bits as one call each, in order."""
    from cardiomesh_cli.algorithms import curvature as C

    P, F = _jittered_sphere()
    n = len(P)
    one = C._quadric_curvatures(P, F, 5)
    W = C._qf_walk(F, n)
    X = np.random.default_rng(1).normal(size=(n, 9))
    plain = C._qf_diffuse(W, X.copy(), np.empty_like(X), 4)
    monkeypatch.setattr(C, "DIFFUSE_SPLIT_POINTS", 0)
    monkeypatch.setattr(C, "WALK_THREAD_POINTS", 0)
    monkeypatch.setenv("CARDIOMESH_THREADS", threads)
    split = C._qf_diffuse(W, X.copy(), np.empty_like(X), 4)
    assert np.array_equal(split, plain)
    assert np.array_equal(split, W.tocsr() @ (W.tocsr() @ (W.tocsr() @ (W.tocsr() @ X))))
    for a, b in zip(one, C._quadric_curvatures(P, F, 5)):
        assert np.array_equal(a, b)


def test_raise_by_runs_is_the_fancy_indexed_one():
    """``_qf_raise`` adds its y- and z-terms over runs of consecutive positions: the bits
    of the fancy-indexed form it replaced (out[:, up] += C · lin)."""
    from cardiomesh_cli.algorithms import curvature as C

    rng = np.random.default_rng(4)
    for d in range(1, 5):
        Cd = rng.normal(size=(3, len(C._QF_EXP[d - 1]), 257))
        lin = rng.normal(size=(3, 257))
        up = C._QF_UP[d - 1]
        want = np.empty((3, len(C._QF_EXP[d]), 257))
        m = Cd.shape[1]
        np.multiply(Cd, lin[0], out=want[:, :m])
        want[:, m:] = 0.0
        want[:, up[1]] += Cd * lin[1]
        want[:, up[2]] += Cd * lin[2]
        assert np.array_equal(C._qf_raise(Cd, lin, d), want)
