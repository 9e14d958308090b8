"""cardiomesh coordinates: universal ventricular coordinates (after Bayer et al. 2018)."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.algorithms.coordinates import ventricular_coordinates
from cardiomesh_cli.algorithms.fibers import face_nodes
from cardiomesh_cli.io import read_mesh
from conftest import DATA


@pytest.fixture(scope="module")
def lv():
    return read_mesh(DATA / "lv_ellipsoid_tets.vtu")     # lv-tets: apex +x, base x = −6


@pytest.fixture(scope="module")
def biv():
    return read_mesh(DATA / "biv_tets.vtu")              # biv-tets: apex −z, RV towards +x


def test_lv_coordinates(lv):
    c, apex = ventricular_coordinates(lv, [5], [6], [7], reference=(0.0, 1.0, 0.0))
    z, rho, phi = c["uvc_z"], c["uvc_rho"], c["uvc_phi"]
    assert set(c) == {"uvc_z", "uvc_rho", "uvc_phi"}
    assert lv.points[apex, 0] == pytest.approx(24.0, abs=1e-9)          # the epicardial apex
    assert z[apex] == 0 and np.allclose(z[face_nodes(lv, [5])], 1) and z.min() >= -1e-9 and z.max() <= 1 + 1e-9
    assert np.allclose(rho[face_nodes(lv, [6])], 0) and np.allclose(rho[face_nodes(lv, [7])], 1)
    # apico-basal: decreases towards the apex along the epicardium (x grows to the apex)
    epi = face_nodes(lv, [7])
    order = np.argsort(lv.points[epi, 0])
    zb = np.array_split(z[epi][order], 8)
    assert np.all(np.diff([b.mean() for b in zb]) < 0)
    # rotational: the angle about the long axis (apex → base centre ≈ −x), 0 towards +y
    x, y, zz = lv.points.T
    far = np.hypot(y, zz) > 3
    expected = np.arctan2(-zz, y)                                       # e2 = (−x) × y = −z
    d = np.angle(np.exp(1j * (phi - expected)))[far]
    assert np.abs(d).max() < 0.02
    assert phi.min() >= -np.pi and phi.max() <= np.pi


def test_biv_coordinates(biv):
    c, apex = ventricular_coordinates(biv, [2], [3], [1], [4])
    assert set(c) == {"uvc_z", "uvc_rho", "uvc_phi", "uvc_v"}
    v, rho = c["uvc_v"], c["uvc_rho"]
    lv_n, rv_n, epi_n = face_nodes(biv, [3]), face_nodes(biv, [4]), face_nodes(biv, [1])
    assert set(np.unique(v)) == {-1.0, 1.0}
    assert np.all(v[lv_n] == -1)                        # the LV (and its septum) is −1
    free, sept = rv_n[v[rv_n] > 0], rv_n[v[rv_n] < 0]
    assert len(free) > len(sept) > 0
    # the RV free wall lies further out towards the RV (+x) than the septal surface
    assert biv.points[free, 0].mean() > biv.points[sept, 0].mean() + 5
    # transmural: 0 on both endocardia's free walls, 1 on EPI and (for the LV) on the RV septal surface
    assert np.allclose(rho[lv_n], 0) and np.allclose(rho[epi_n], 1)
    only_free = np.setdiff1d(free, np.concatenate([epi_n, lv_n]))
    assert np.allclose(rho[only_free], 0) and np.allclose(rho[sept], 1)
    assert 0.15 < np.mean(v > 0) < 0.6
    # rotational: 0 towards the RV, so the RV free wall sits around φ = 0
    assert np.abs(np.median(c["uvc_phi"][free])) < 0.5


def test_cli_coordinates_and_bad_input(cli, tmp_path):
    out = tmp_path / "uvc.vtu"
    r = cli("coordinates", DATA / "biv_tets.vtu", "-o", out, "--base", "2", "--endo", "3", "--epi", "1",
            "--rv-endo", "4")
    assert r.code == 0, r.err
    m = read_mesh(out)
    assert {"uvc_z", "uvc_rho", "uvc_phi", "uvc_v"} <= set(m.point_data)
    for args in (["--base", "2", "--endo", "3", "--epi", "77"], ["--base", "2", "--endo", "3", "--epi", "3"],
                 ["--base", "2", "--endo", "3", "--epi", "1", "--reference", "0,0,nan"]):
        r = cli("coordinates", DATA / "biv_tets.vtu", "-o", tmp_path / "x.vtu", *args)
        lines = [ln for ln in r.err.strip().splitlines() if ln.strip()]
        assert r.code == 2 and len(lines) == 1 and lines[0].startswith("error:"), r.err
