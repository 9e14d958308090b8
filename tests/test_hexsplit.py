"""The one-pass tet-hex (cardiomesh_cli.hexsplit): the template, the result equal to
splitting pass by pass, and checks that see a wrong id."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.algorithms.tet_hex import template as hexsplit
from cardiomesh_cli.cli import main
from cardiomesh_cli.errors import InputError, MeshError
from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.mesh import VolumeMesh
from cardiomesh_cli.kernels.quality import hex_scaled_jacobian
from cardiomesh_cli.validate import hex_mesh_problems
from cardiomesh_cli.kernels.cells import hex_volumes
from cardiomesh_cli.algorithms.tet_hex.passes import refine_by_splitting, tet_to_hex

from conftest import DATA  # noqa: E402  (the session's generated sample data)


def canon(x):
    x = np.round(x, 8)
    return x[np.lexsort(x.T[::-1])]


@pytest.fixture(scope="module")
def wall():
    m = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    m.point_data["xyz"] = m.points.copy()
    m.point_data["label"] = np.arange(m.n_points) % 7
    return m


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_template_counts_and_checks(n):
    t = hexsplit.template(n)
    m = 2 ** n
    assert len(t.hexes) == 4 * 8 ** n and len(t.quads) == 3 * 4 ** n
    assert t.n_edge == 2 * m - 1  # an edge: its midpoint, each half cut into m
    # independent of the template's own checks: the quads of a boundary triangle tile it
    # (reference triangle 0, e1, e2 — no weight on vertex 3 — of area 1/2), none degenerate
    assert np.all(t.weights[np.unique(t.quads), 3] == 0)
    X = t.weights[:, 1:] / t.denom
    q = X[t.quads]
    area = 0.5 * (np.linalg.norm(np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]), axis=1)
                  + np.linalg.norm(np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 0]), axis=1))
    assert abs(area.sum() - 0.5) < 1e-12 and np.all(area > 0)


@pytest.mark.parametrize("n", [0, 1, 2])
def test_split_equals_splitting_pass_by_pass(wall, n):
    if n == 2:  # 1.6M hexahedra on the whole wall: the first 800 tetrahedra suffice
        from test_tethex import sub_mesh

        part = sub_mesh(wall, 800)
        part.point_data = {k: v for k, v in wall.point_data.items()}
        wall = part
    a = hexsplit.split(wall, n)
    b = tet_to_hex(wall)
    for _ in range(n):
        b = refine_by_splitting(b)
    assert (a.n_cells, a.n_faces, a.n_points) == (b.n_cells, b.n_faces, b.n_points)
    assert np.allclose(canon(a.points), canon(b.points), atol=1e-12)
    assert np.allclose(canon(a.points[a.cells].mean(1)), canon(b.points[b.cells].mean(1)), atol=1e-12)
    assert np.allclose(canon(a.points[a.faces].mean(1)), canon(b.points[b.faces].mean(1)), atol=1e-12)
    assert hex_mesh_problems(a) == []
    assert hex_scaled_jacobian(a.points, a.cells).min() > 0
    assert hex_volumes(a.points, a.cells).sum() == pytest.approx(hex_volumes(b.points, b.cells).sum(), rel=1e-12)
    # tags: volume tags per tet, face tags per triangle; quads face the triangle's way
    assert np.array_equal(np.bincount(a.face_tags), 4 ** n * np.bincount(np.repeat(wall.face_tags, 3)))
    assert set(np.unique(a.volume_tags)) == set(np.unique(wall.volume_tags))
    q = a.points[a.faces]
    qn = np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1])
    tri = wall.points[wall.faces]
    tn = np.repeat(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), 3 * 4 ** n, axis=0)
    assert (np.einsum("ij,ij->i", qn, tn) > 0).all()
    # a linear point array is reproduced exactly; labels stay labels of the tet's vertices
    assert np.allclose(a.point_data["xyz"], a.points, atol=1e-12)
    assert a.point_data["label"].dtype.kind == "i" and set(np.unique(a.point_data["label"])) <= set(range(7))


def test_negatively_oriented_tets_are_turned(wall):
    flipped = wall.copy()
    flipped.cells = flipped.cells[:, [0, 2, 1, 3]]
    a = hexsplit.split(flipped, 1)
    assert hex_scaled_jacobian(a.points, a.cells).min() > 0 and hex_mesh_problems(a) == []


def test_a_wrong_edge_orientation_is_caught(wall, monkeypatch):
    """If the orientation rule of edge points were wrong, neighbours would disagree:
    the affine-position check refuses the result."""
    good = hexsplit.template(1)
    bad = dataclasses.replace(good, edge_fwd=good.edge_rev, edge_rev=good.edge_fwd)
    monkeypatch.setattr(hexsplit, "template", lambda n: bad)
    with pytest.raises(MeshError, match="internal error"):
        hexsplit.split(wall, 1)


def test_a_wrong_face_permutation_is_caught(wall, monkeypatch):
    good = hexsplit.template(2)
    fp = good.face_pos.copy()
    fp[:, [1, 2]] = fp[:, [2, 1]]
    monkeypatch.setattr(hexsplit, "template", lambda n: dataclasses.replace(good, face_pos=fp))
    with pytest.raises(MeshError, match="internal error"):
        hexsplit.split(wall, 2)


def test_boundary_triangle_not_a_tet_face_is_an_input_error(wall):
    m = wall.copy()
    m.faces = m.faces.copy()
    m.faces[0, 2] = m.faces[40, 1] if m.faces[40, 1] not in m.faces[0] else m.faces[41, 1]
    with pytest.raises(InputError, match="not faces of a tetrahedron"):
        hexsplit.split(m, 0)


def test_cli_large_output_is_checked_through_the_template(tmp_path, monkeypatch, capsys):
    """Above the generic-check limit the CLI relies on split()'s checks (and says so)."""
    import importlib

    tethex_plugin = importlib.import_module("cardiomesh_plugins.tethex")
    monkeypatch.setattr(tethex_plugin, "GENERIC_CHECK_LIMIT", 0)
    out = tmp_path / "hex.vtu"
    rc = main(["tethex", str(DATA / "lv_ellipsoid_wall.mesh"), "--rbs", "1", "-o", str(out)])
    assert rc == 0
    assert "checked through the template" in capsys.readouterr().err
    h = read_mesh(out)
    assert h.n_cells == read_mesh(DATA / "lv_ellipsoid_wall.mesh").n_cells * 32 and hex_mesh_problems(h) == [] and hex_scaled_jacobian(h.points, h.cells).min() > 0
    assert set(np.unique(h.face_tags)) == {5, 6, 7}


def test_unit_tet_one_pass():
    m = VolumeMesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.array([[0, 1, 2, 3]]), "tetra", [3])
    a = hexsplit.split(m, 1)
    assert a.n_cells == 32 and hex_volumes(a.points, a.cells).sum() == pytest.approx(1 / 6, rel=1e-12)


def test_wide_ids_fallback_gives_the_same_mesh(wall, monkeypatch):
    """Meshes with ≥ 2**21 points cannot pack a face into one int64: the row-sort
    fallback for tet faces and boundary triangles gives the same result."""
    a = hexsplit.split(wall, 1)
    monkeypatch.setattr(hexsplit, "_face_keys", lambda *args: None)
    b = hexsplit.split(wall, 1)
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.faces, b.faces)
    assert np.array_equal(a.points, b.points)
