"""refine: local refinement by h = max(m, α f^β) with the far mesh untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.cli import main
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.algorithms.mesh_refinement import element_sizes, refine_mesh, refinement_size
from cardiomesh_cli.validate import tet_mesh_problems
from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
from cardiomesh_cli.kernels.cells import unique_rows

from conftest import DATA  # noqa: E402  (the session's generated sample data)
P0 = np.array([9.0, 10.0, 0.0])  # a point inside the LV wall


@pytest.fixture(scope="module")
def lv():
    wall = read_mesh(DATA / "lv_ellipsoid_wall.vtp")
    m, _, _ = tetmesh(wall, size=2.0, volume_tag=8)
    m.point_data["dist"] = np.linalg.norm(m.points - P0, axis=1)
    return m


def test_refinement_size_formula():
    f = np.array([-1.0, 0.0, 1.0, 4.0, 100.0])
    h = refinement_size(f, 0.5, 0.5, 0.3)
    assert np.allclose(h, [0.3, 0.3, 0.5, 1.0, 5.0])


def test_refine_near_point_reaches_min_and_keeps_far_elements(lv):
    m_size = 0.6
    out, rep = refine_mesh(lv, lv.point_data["dist"], alpha=0.25, beta=1.0, minimum=m_size)
    assert 0 < rep["tetrahedra_to_refine"] < lv.n_cells / 3
    assert out.n_cells > lv.n_cells
    # edges whose midpoint is within 1 mm of the point: about the minimum size
    e = np.sort(out.cells[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2), axis=1)
    _, _, first = unique_rows(e)
    e = e[first]
    mid = 0.5 * (out.points[e[:, 0]] + out.points[e[:, 1]])
    near = np.linalg.norm(mid - P0, axis=1) < 1.0
    L = np.linalg.norm(out.points[e[near, 0]] - out.points[e[near, 1]], axis=1)
    assert near.sum() > 20
    assert 0.7 * m_size < np.median(L) < 1.45 * m_size
    # tetrahedra already at or below the target size are bit-identical in the output;
    # far from the point (every vertex > 16 mm away, h ≥ 4 mm) that is all of them
    needs = element_sizes(lv.points, lv.cells) > refinement_size(lv.point_data["dist"], 0.25, 1.0, m_size)[lv.cells].min(1)
    far = (lv.point_data["dist"][lv.cells] > 16).all(axis=1)
    assert far.sum() > lv.n_cells / 4 and not (far & needs).any()
    pin = lv.points[lv.cells[~needs]]                  # (k, 4, 3)
    index = {tuple(p): i for i, p in enumerate(out.points.tolist())}
    ids = np.array([[index.get(tuple(v), -1) for v in tet] for tet in pin.tolist()])
    assert (ids >= 0).all()                            # exact coordinates kept
    key_out = np.sort(out.cells, axis=1)
    n, inv, _ = unique_rows(np.concatenate([np.sort(ids, axis=1), key_out]))
    present = np.zeros(n, bool)
    present[inv[len(ids):]] = True
    assert present[inv[:len(ids)]].all()               # and the same tetrahedra
    # tags and geometry preserved
    assert set(np.unique(out.volume_tags)) == {8}
    assert set(np.unique(out.face_tags)) == {5, 6, 7}
    vol = topology.tet_volumes(out.points, out.cells)
    assert vol.min() > 0
    assert vol.sum() == pytest.approx(topology.tet_volumes(lv.points, lv.cells).sum(), rel=2e-3)
    for t in (5, 6, 7):
        a0 = topology.triangle_areas(lv.points, lv.faces[lv.face_tags == t]).sum()
        a1 = topology.triangle_areas(out.points, out.faces[out.face_tags == t]).sum()
        assert a1 == pytest.approx(a0, rel=5e-3)
    assert tet_mesh_problems(out) == []
    # the driving array is carried onto the new points (≈ the distance it encodes)
    # (linear interpolation of a distance: exact on kept vertices, small error elsewhere)
    true = np.linalg.norm(out.points - P0, axis=1)
    err = np.abs(out.point_data["dist"] - true)
    assert err[true > 5].max() < 0.5  # (near the cone tip at P0 a linear interpolant errs by ~h)
    assert np.all(err[ids.ravel()] < 1e-12)


def test_nothing_to_refine_leaves_mesh_unchanged(lv):
    out, rep = refine_mesh(lv, lv.point_data["dist"], alpha=10.0, beta=1.0, minimum=5.0)
    assert rep["tetrahedra_to_refine"] == 0
    assert np.array_equal(out.cells, lv.cells) and np.array_equal(out.points, lv.points)


def test_cli_refine(tmp_path, lv):
    src = tmp_path / "lv.vtu"
    write_mesh(lv, src)
    out = tmp_path / "fine.vtu"
    rc = main(["refine", str(src), "--array", "dist", "--alpha", "0.25", "--beta", "1", "--min", "0.6", "-o", str(out)])
    assert rc == 0
    m = read_mesh(out)
    assert m.n_cells > lv.n_cells and set(np.unique(m.face_tags)) == {5, 6, 7}


@pytest.mark.parametrize("args, message", [
    (["--array", "nope", "--alpha", "1", "--beta", "1", "--min", "1"], "no point array"),
    (["--array", "dist", "--alpha", "-1", "--beta", "1", "--min", "1"], "positive"),
])
def test_cli_refine_rejects(tmp_path, lv, capsys, args, message):
    src = tmp_path / "lv.vtu"
    write_mesh(lv, src)
    out = tmp_path / "o.vtu"
    rc = main(["refine", str(src), *args, "-o", str(out)])
    assert rc == 2 and not out.exists()
    assert message in capsys.readouterr().err


def test_cli_refine_by_distance_to_a_ring(tmp_path, lv):
    """--distance-to: f = distance to a polyline (a ring of radius 10 round the long axis at x = 9)."""
    src = tmp_path / "lv.vtu"
    write_mesh(lv, src)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = tmp_path / "ring.csv"
    ring.write_text("\n".join(f"9,{10 * np.cos(a):.6f},{10 * np.sin(a):.6f}" for a in t) + "\n")
    out = tmp_path / "fine.vtu"
    rc = main(["refine", str(src), "--distance-to", str(ring), "--alpha", "0.6", "--beta", "1", "--min", "1.0",
               "-o", str(out)])
    assert rc == 0
    m = read_mesh(out)
    assert "distance" in m.point_data and m.n_cells > 1.3 * lv.n_cells
    # the refined tetrahedra lie along the ring: small edges near it, none far from it
    c = m.points[m.cells].mean(axis=1)
    r = np.hypot(c[:, 1], c[:, 2])
    d_ring = np.hypot(c[:, 0] - 9, r - 10)
    size = element_sizes(m.points, m.cells)
    assert np.median(size[d_ring < 1.5]) < 1.5 * 1.0          # ≈ m at the ring
    assert np.median(size[d_ring > 9]) > 1.6                   # far: the input's ~2 mm
    assert m.n_cells > 1.5 * lv.n_cells
