"""tethex: tet → 4 hexes, triangle → 3 quads, refine-by-splitting (paper §2.4.3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.cli import main
from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.mesh import VolumeMesh
from cardiomesh_cli.kernels.quality import hex_scaled_jacobian
from cardiomesh_cli.kernels.cells import hex_faces, hex_volumes, unique_rows
from cardiomesh_cli.validate import hex_mesh_problems
from cardiomesh_cli.algorithms.tet_hex.passes import hex_topology, hex_topology_problems
from cardiomesh_cli.algorithms.tet_hex import tethex

from conftest import DATA  # noqa: E402  (the session's generated sample data)
UNIT = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])


def unit_tet_mesh():
    tets = np.array([[0, 1, 2, 3]])
    faces, _ = topology.tet_boundary_faces(tets)
    return VolumeMesh(UNIT, tets, "tetra", [8], faces, [1, 2, 3, 4])


def sub_mesh(m, k):
    """The first k tetrahedra with the tagged faces that belong to them."""
    tets = m.cells[:k]
    tf = np.sort(tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]].reshape(-1, 3), axis=1)
    ff = np.sort(m.faces, axis=1)
    n, inv, _ = unique_rows(np.concatenate([tf, ff]))
    in_tets = np.zeros(n, bool)
    in_tets[inv[:len(tf)]] = True
    keep = in_tets[inv[len(tf):]]
    assert keep.sum() > 100
    return VolumeMesh(m.points, tets, "tetra", m.volume_tags[:k], m.faces[keep], m.face_tags[keep])


def face_counts(hexes):
    n, inv, _ = unique_rows(np.sort(hex_faces(hexes), axis=1))
    return np.bincount(inv, minlength=n)


def test_unit_tet_gives_four_hexes_same_volume():
    h = tethex(unit_tet_mesh())
    assert h.cell_type == "hexahedron" and h.n_cells == 4 and h.n_faces == 12
    # 4 vertices + 6 edge midpoints + 4 face centroids + 1 barycentre
    assert h.n_points == 15
    vols = hex_volumes(h.points, h.cells)
    assert np.all(vols > 0)
    assert vols.sum() == pytest.approx(1 / 6, rel=1e-12)
    assert hex_scaled_jacobian(h.points, h.cells).min() > 0.4
    assert h.volume_tags.tolist() == [8] * 4
    assert sorted(h.face_tags.tolist()) == sorted([1, 2, 3, 4] * 3)
    # the 12 quads are exactly the 12 boundary faces of the 4 hexes
    assert hex_mesh_problems(h) == []
    assert (face_counts(h.cells) == 1).sum() == 12
    # every quad lies in the plane of its triangle and keeps its orientation
    tri_n = topology.triangle_normals(UNIT, topology.tet_boundary_faces(np.array([[0, 1, 2, 3]]))[0])
    q = h.points[h.faces]
    qn = np.cross(q[:, 1] - q[:, 0], q[:, 3] - q[:, 0])
    assert np.all(np.einsum("ij,ij->i", qn, np.repeat(tri_n, 3, axis=0)) > 0)


@pytest.mark.parametrize("rbs", [1, 2])
def test_rbs_conserves_volume_and_multiplies_counts(rbs):
    m = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    if rbs == 2:  # keep it fast: the tets near the base and their tagged faces
        m = sub_mesh(m, 1200)
    h0 = tethex(m, 0)
    h = tethex(m, rbs)
    assert h.n_cells == h0.n_cells * 8 ** rbs == m.n_cells * 4 * 8 ** rbs   # vmtk drops every hex here
    assert h.n_faces == h0.n_faces * 4 ** rbs == m.n_faces * 3 * 4 ** rbs
    v_tet = topology.tet_volumes(m.points, m.cells).sum()
    assert hex_volumes(h0.points, h0.cells).sum() == pytest.approx(v_tet, rel=1e-12)
    assert hex_volumes(h.points, h.cells).sum() == pytest.approx(v_tet, rel=1e-12)
    # conforming: every face in one or two hexes; the boundary quads are exactly the
    # hexes' boundary faces (vmtk leaves quads that match no hexahedron face)
    assert hex_mesh_problems(h) == []
    c = face_counts(h.cells)
    assert c.max() == 2
    if rbs < 2:  # the full mesh: its tagged faces are its whole boundary
        assert (c == 1).sum() == h.n_faces
    assert set(np.unique(h.face_tags)) == {5, 6, 7} and set(np.unique(h.volume_tags)) == {8}
    for t in (5, 6, 7):  # each tag keeps its area (the quads of planar triangles are planar)
        tri = m.faces[m.face_tags == t]
        a_tri = topology.triangle_areas(m.points, tri).sum()
        q = h.faces[h.face_tags == t]
        a_q = (topology.triangle_areas(h.points, q[:, [0, 1, 2]]).sum()
               + topology.triangle_areas(h.points, q[:, [0, 2, 3]]).sum())
        assert a_q == pytest.approx(a_tri, rel=1e-9)


@pytest.mark.parametrize("rbs", [0, 1, 2])
def test_positive_scaled_jacobian_on_lv_tets(rbs):
    m = read_mesh(DATA / "lv_ellipsoid_tets.vtu")
    if rbs == 2:  # 1.6M hexes on the full mesh: a connected subset keeps it fast
        m = VolumeMesh(m.points, m.cells[:1500], "tetra", m.volume_tags[:1500])
    h = tethex(m, rbs)
    sj = hex_scaled_jacobian(h.points, h.cells)
    assert sj.min() > 0.1
    assert len(sj) == len(m.cells) * 4 * 8 ** rbs
    assert np.all(h.volume_tags == 8)
    c = face_counts(h.cells)
    assert c.max() == 2


def test_no_python_level_duplicates_of_new_points():
    """Shared edges and faces give one new point: no two points coincide."""
    m = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    h = tethex(m, 1)
    r = np.round(h.points / h.diagonal(), 12)
    assert len(np.unique(r, axis=0)) == h.n_points
    assert len(np.unique(h.cells)) == h.n_points


tet_points = st.lists(st.tuples(*[st.floats(-10, 10, allow_nan=False, width=32)] * 3), min_size=4, max_size=4)


@settings(max_examples=60, deadline=None)
@given(tet_points)
def test_every_hex_of_a_valid_tet_has_positive_jacobian(pts):
    p = np.array(pts, float)
    vol = np.dot(p[1] - p[0], np.cross(p[2] - p[0], p[3] - p[0])) / 6
    edges = [np.linalg.norm(p[i] - p[j]) for i in range(4) for j in range(i + 1, 4)]
    # a valid tet: non-degenerate relative to its size (either orientation)
    if max(edges) == 0 or abs(vol) < 1e-3 * max(edges) ** 3:
        return
    tets = np.array([[0, 1, 2, 3]])
    faces, _ = topology.tet_boundary_faces(tets if vol > 0 else tets[:, [0, 2, 1, 3]])
    m = VolumeMesh(p, tets, "tetra", [1], faces, [2, 2, 2, 2])
    for rbs in (0, 1):
        h = tethex(m, rbs)
        assert hex_scaled_jacobian(h.points, h.cells).min() > 0
        assert hex_volumes(h.points, h.cells).sum() == pytest.approx(abs(vol), rel=1e-9)
        assert hex_mesh_problems(h) == []


def test_cli_tethex_writes_tagged_conforming_hexes(tmp_path):
    out = tmp_path / "hex.vtu"
    rc = main(["tethex", str(DATA / "lv_ellipsoid_wall.mesh"), "--rbs", "1", "-o", str(out)])
    assert rc == 0 and out.exists()
    h = read_mesh(out)
    assert h.cell_type == "hexahedron" and h.n_cells == read_mesh(DATA / "lv_ellipsoid_wall.mesh").n_cells * 32
    assert set(np.unique(h.face_tags)) == {5, 6, 7} and set(np.unique(h.volume_tags)) == {8}
    assert hex_scaled_jacobian(h.points, h.cells).min() > 0
    assert hex_mesh_problems(h) == []


def test_cli_tethex_rejects_a_surface_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "hex.vtu"
    rc = main(["tethex", str(DATA / "lv_ellipsoid_wall.vtp"), "-o", str(out)])
    assert rc == 2 and not out.exists()
    assert "surface" in capsys.readouterr().err


def test_cli_tethex_rejects_inverted_tets(tmp_path):
    out = tmp_path / "hex.vtu"
    rc = main(["tethex", str(DATA / "bad" / "inverted_tets.vtu"), "-o", str(out)])
    assert rc == 2 and not out.exists()


def canon(x):
    x = np.round(x, 8)
    return x[np.lexsort(x.T[::-1])]


def test_carried_topology_matches_the_one_pass_split_and_checks_exactly():
    """Two RBS passes with carried edge/face ids = the one-pass template split
    (hexsplit), and the carried O(n) check is exact."""
    from cardiomesh_cli.algorithms.tet_hex.template import split

    m = sub_mesh(read_mesh(DATA / "lv_ellipsoid_wall.mesh"), 600)
    a = split(m, 2)
    b, topo = tethex(m, 2, return_topology=True)
    assert a.n_cells == b.n_cells and a.n_points == b.n_points and a.n_faces == b.n_faces
    assert np.allclose(canon(a.points), canon(b.points))
    assert np.allclose(canon(a.points[a.cells].mean(1)), canon(b.points[b.cells].mean(1)))
    assert np.allclose(canon(a.points[a.faces].mean(1)), canon(b.points[b.faces].mean(1)))
    ref = hex_topology(b.cells, b.faces)
    assert (ref.n_edges, ref.n_faces) == (topo.n_edges, topo.n_faces)
    assert hex_topology_problems(b, topo) == [] and hex_mesh_problems(b) == []
    # the check sees a broken mesh: one hexahedron moved onto another's vertex
    bad = b.copy()
    bad.cells[0, 0] = bad.cells[1, 6]
    assert hex_topology_problems(bad, topo)
    bad = b.copy()
    bad.faces[0] = bad.faces[0][[1, 2, 3, 0]][[0, 1, 2, 3]] + 0
    bad.faces[0, 2] = bad.faces[5, 2]
    assert hex_topology_problems(bad, topo)


def _sj_reference(points, hexes):
    """Scaled Jacobian corner by corner, straight from the definition."""
    nb = [[1, 3, 4], [2, 0, 5], [3, 1, 6], [0, 2, 7], [7, 5, 0], [4, 6, 1], [5, 7, 2], [6, 4, 3]]
    out = np.full(len(hexes), np.inf)
    for c in range(8):
        v = [points[hexes[:, k]] - points[hexes[:, c]] for k in nb[c]]
        v = [x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300) for x in v]
        out = np.minimum(out, np.einsum("ij,ij->i", v[0], np.cross(v[1], v[2])))
    return out


def test_fast_scaled_jacobian_equals_the_definition():
    """The shared-edge, chunked evaluation gives the per-corner definition exactly,
    on good, distorted, inverted and collapsed hexahedra (more than one chunk)."""
    rng = np.random.default_rng(3)
    cube = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])
    n = 70_000
    pts = (cube[None] + rng.normal(scale=0.25, size=(n, 8, 3))).reshape(-1, 3)
    hexes = np.arange(8 * n).reshape(n, 8)
    hexes[:10] = hexes[:10][:, [4, 5, 6, 7, 0, 1, 2, 3]]  # inverted
    hexes[10:20, 1] = hexes[10:20, 0]  # a collapsed edge
    got, want = hex_scaled_jacobian(pts, hexes), _sj_reference(pts, hexes)
    assert np.allclose(got, want, atol=1e-12)
    assert (got[:20] <= 0).all() and 0 < (got > 0).sum() < n
    assert hex_scaled_jacobian(cube, np.arange(8)[None])[0] == pytest.approx(1.0)


def test_topology_check_sees_a_hex_with_two_corners_swapped_across_a_face():
    m = sub_mesh(read_mesh(DATA / "lv_ellipsoid_wall.mesh"), 600)
    b, topo = tethex(m, 1, return_topology=True)
    bad = b.copy()
    bad.cells[7] = bad.cells[7][[0, 1, 2, 3, 5, 4, 7, 6]]  # keeps the vertex set, breaks edges and faces
    probs = hex_topology_problems(bad, topo)
    assert "inconsistent hexahedron edges" in probs and "inconsistent hexahedron faces" in probs


def test_keyed_hex_conformity_check_agrees_with_the_row_sort(monkeypatch):
    """hex_mesh_problems by packed face keys = by sorting rows, on a good mesh, with
    duplicated hexahedra, a quad that is no hex face, and two different faces that
    share their three smallest vertices (the keyed path defers to the exact sort)."""
    from cardiomesh_cli import validate

    h = tethex(sub_mesh(read_mesh(DATA / "lv_ellipsoid_wall.mesh"), 600), 0)
    cases = [h]
    c = h.copy(); c.cells = np.vstack([c.cells, c.cells[:5]]); cases.append(c)
    c = h.copy(); c.faces[0, 0] = c.faces[7, 2]; cases.append(c)
    c = h.copy(); c.cells = np.vstack([c.cells, c.cells[:5][:, [0, 1, 2, 3, 4, 5, 7, 6]]]); cases.append(c)
    fast = [hex_mesh_problems(c) for c in cases]
    assert validate._hex_mesh_problems_keyed(cases[3]) is None
    monkeypatch.setattr(validate, "keys_fit", lambda n: False)
    assert fast == [hex_mesh_problems(c) for c in cases]
    assert fast[0] == [] and all(fast[1:])
