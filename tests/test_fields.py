"""Curvature and the shared point-field helpers of cardiomesh_cli.fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.algorithms.curvature import curvature
from cardiomesh_cli.kernels.point_fields import fill_invalid, point_adjacency, tag_points

from conftest import DATA  # noqa: E402  (the session's generated sample data)


def _sphere(r=10.0, nsub=4):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub)
    return np.asarray(s.points, float), np.asarray(s.regular_faces, np.int64)


def _tube(r=5.0, length=40.0, nu=64, nv=80):
    from conftest import tube

    return tube(r, length, nu, nv)


@pytest.mark.parametrize("kind, expected", [("mean", 0.1), ("max", 0.1), ("min", 0.1), ("gaussian", 0.01)])
def test_sphere_curvatures(kind, expected):
    P, F = _sphere(10.0, 4)
    k = curvature(P, F, kind)
    assert np.all(np.isfinite(k))
    assert np.allclose(k, expected, rtol=0.04)
    # the sign follows the orientation: reversed triangles give negative curvature
    kf = curvature(P, F[:, ::-1].copy(), kind)
    if kind == "gaussian":
        assert np.allclose(kf, k, rtol=1e-6)       # κ1 κ2 does not change sign
    else:
        assert np.allclose(kf, -k, rtol=0.04)
        assert np.allclose(curvature(P, F[:, ::-1].copy(), kind, absolute=True), np.abs(kf))


@pytest.mark.parametrize("kind, expected", [("mean", 0.1), ("max", 0.1), ("min", 0.1), ("gaussian", 0.01)])
def test_sphere_curvatures_discrete(kind, expected):
    P, F = _sphere(10.0, 4)
    k = curvature(P, F, kind, method="discrete")
    assert np.allclose(k, expected, rtol=0.04)
    assert np.allclose(curvature(P, F[:, ::-1].copy(), "mean", method="discrete"), -curvature(P, F, "mean", method="discrete"))


def test_cylinder_principal_curvatures_discrete():
    P, F = _tube(5.0)
    inner = (P[:, 2] > 8) & (P[:, 2] < 32)
    assert np.allclose(curvature(P, F, "mean", method="discrete")[inner], 0.1, rtol=0.03)
    assert np.allclose(curvature(P, F, "max", method="discrete")[inner], 0.2, rtol=0.03)
    assert np.all(np.isfinite(curvature(P, F, "mean", method="discrete")))   # boundary filled


def test_cylinder_principal_curvatures():
    r = 5.0
    P, F = _tube(r)
    inner = (P[:, 2] > 8) & (P[:, 2] < 32)        # away from the open ends
    kmax = curvature(P, F, "max")[inner]
    kmin = curvature(P, F, "min")[inner]
    mean = curvature(P, F, "mean")[inner]
    gauss = curvature(P, F, "gaussian")
    assert np.allclose(kmax, 1 / r, rtol=0.06)   # libigl's quadric fit: +5% on this tube
    assert np.allclose(kmin, 0.0, atol=0.01 / r)
    assert np.allclose(mean, 0.5 / r, rtol=0.06)
    assert np.allclose(gauss[inner], 0.0, atol=1e-3 / r ** 2)
    assert np.all(np.isfinite(gauss))               # boundary vertices too (no angle defect there)


@pytest.mark.parametrize("name", ["lv_ellipsoid_wall.vtp", "biv_wall.vtp", "lv_ellipsoid_endo_open.vtp",
                                  "atrium_open.vtp"])
def test_curvature_robust_on_sample_data(name):
    from cardiomesh_cli.io import read_mesh

    s = read_mesh(DATA / name)
    for kind in ("mean", "gaussian", "min", "max"):
        k = curvature(s.points, s.triangles, kind)
        assert k.shape == (s.n_points,) and np.all(np.isfinite(k))
    kmax, kmin = curvature(s.points, s.triangles, "max"), curvature(s.points, s.triangles, "min")
    assert np.all(kmax >= kmin - 1e-12)


def test_curvature_smoothing_option_reduces_spread():
    from cardiomesh_cli.io import read_mesh

    s = read_mesh(DATA / "biv_wall.vtp")
    raw = curvature(s.points, s.triangles, "mean")
    sm = curvature(s.points, s.triangles, "mean", smooth_iterations=10)
    assert sm.std() < raw.std() and sm.min() >= raw.min() and sm.max() <= raw.max()


def test_cli_curvature(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    out = tmp_path / "c.vtp"
    r = cli("curvature", DATA / "lv_ellipsoid_endo_closed.vtp", "--kind", "mean", "--absolute",
            "--name", "curv", "-o", out)
    assert r.code == 0, r.err
    s = read_mesh(out)
    assert s.point_data["curv"].min() >= 0 and s.n_cells == read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp").n_cells
    assert s.has_tags
    bad = tmp_path / "bad.vtp"
    r = cli("curvature", DATA / "lv_ellipsoid_endo_closed.vtp", "--kind", "shape", "-o", bad)
    assert r.code == 2 and "--kind" in r.err and not bad.exists()
    r = cli("curvature", DATA / "bad" / "nonmanifold_edge.vtp", "--kind", "mean", "-o", bad)
    assert r.code == 2 and "non-manifold" in r.err and not bad.exists()


def test_helpers():
    P, F = _sphere(1.0, 1)
    a = point_adjacency(len(P), F)
    assert (a != a.T).nnz == 0 and set(np.unique(a.data)) == {1.0}
    deg = np.asarray(a.sum(1)).ravel()
    assert deg.min() == 5 and deg.max() == 6            # icosphere valences
    tags = np.where(P[F].mean(1)[:, 2] > 0, 1, 2)
    on1 = tag_points(len(P), F, tags, [1])
    assert on1.sum() == len(np.unique(F[tags == 1]))
    # filling: invalid values get neighbour averages of valid ones, valid stay
    v = P[:, 2].copy()
    valid = np.ones(len(P), bool)
    valid[[0, 5, 7]] = False
    filled = fill_invalid(len(P), F, np.where(valid, v, 1e9), valid)
    assert np.array_equal(filled[valid], v[valid]) and np.all(np.abs(filled) <= 1.0)
