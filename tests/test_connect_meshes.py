"""connect meshes: mesh-connection of two stacked chambers at their annuli (paper §2.4.1)."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli import samples
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.cli import main
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.mesh import VolumeMesh
from cardiomesh_cli.algorithms.mesh_connection import connect_meshes
from cardiomesh_cli.validate import tet_mesh_problems
from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
from cardiomesh_cli.kernels.cells import unique_rows

GAP = 3.0
BASE = -6.0


def stacked_chambers(size: float = 2.5):
    """An LV wall (base annulus tag 5 at x = -6) and its mirror image 3 mm below
    (tags 15/16/17, base annulus at x = -9): two chambers with matching annuli."""
    w = samples.lv_wall(size=size)
    m1, _, _ = tetmesh(w, size=size, volume_tag=8)
    p = m1.points.copy()
    p[:, 0] = 2 * BASE - GAP - p[:, 0]
    m2 = VolumeMesh(p, m1.cells[:, [0, 2, 1, 3]], "tetra", np.full(m1.n_cells, 8, np.int32),
                    m1.faces[:, ::-1], m1.face_tags + 10)
    return m1, m2


@pytest.fixture(scope="module")
def chambers(tmp_path_factory):
    m1, m2 = stacked_chambers()
    d = tmp_path_factory.mktemp("chambers")
    write_mesh(m1, d / "lv.vtu")
    write_mesh(m2, d / "la.vtu")
    return m1, m2, d


def test_stacked_chambers_connect_conformingly(chambers):
    m1, m2, _ = chambers
    out, rep = connect_meshes(m1, m2, [5], [15], size=1.0)
    assert rep["rings"] == 2 and len(rep["wall_tags"]) == 2
    # three volume tags (Ω2's coinciding tag 8 is moved), one per part
    vt = sorted(set(out.volume_tags.tolist()))
    assert len(vt) == 3 and vt[0] == 8
    vols = {t: topology.tet_volumes(out.points, out.cells[out.volume_tags == t]) for t in vt}
    assert all(v.min() > 0 for v in vols.values())
    v1 = topology.tet_volumes(m1.points, m1.cells).sum()
    assert vols[vt[0]].sum() == pytest.approx(v1, rel=1e-12)
    assert vols[vt[1]].sum() == pytest.approx(v1, rel=1e-12)
    # Ω3 fills the annular gap between the two base annuli (polygonal annulus × gap)
    a_base = topology.triangle_areas(m1.points, m1.faces[m1.face_tags == 5]).sum()
    assert vols[vt[2]].sum() == pytest.approx(a_base * GAP, rel=0.01)
    # conforming: no face in more than 2 tets; every T1/T2 triangle now inside, shared by 2 tets
    f = np.sort(out.cells[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]].reshape(-1, 3), axis=1)
    n, inv, _ = unique_rows(f)
    counts = np.bincount(inv, minlength=n)
    assert counts.max() == 2
    for tag in (5, 15):
        tf = np.sort(out.faces[out.face_tags == tag], axis=1)
        n2, inv2, _ = unique_rows(np.concatenate([f, tf]))
        c2 = np.bincount(inv2[:len(f)], minlength=n2)
        assert (c2[inv2[len(f):]] == 2).all()
    # no hanging nodes: the boundary of the tets is one closed manifold surface made of
    # the non-connected faces of both chambers and the walls
    bnd, _ = topology.tet_boundary_faces(out.cells)
    info = topology.edge_info(bnd)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    assert len(bnd) == (m1.face_tags != 5).sum() + (m2.face_tags != 15).sum() + np.isin(out.face_tags, rep["wall_tags"]).sum()
    # every original surface tag kept, plus the walls; duplicate points removed
    assert set(np.unique(out.face_tags)) == {5, 6, 7, 15, 16, 17, *rep["wall_tags"]}
    assert len(np.unique(out.points, axis=0)) == out.n_points
    assert len(np.unique(out.cells)) == out.n_points
    assert tet_mesh_problems(out) == []
    # the two walls are cylinders at the inner and outer annulus radii
    for wtag in rep["wall_tags"]:
        wp = out.points[np.unique(out.faces[out.face_tags == wtag])]
        r = np.linalg.norm(wp[:, 1:], axis=1)
        x = wp[:, 0]
        assert x.min() >= BASE - GAP - 1e-9 and x.max() <= BASE + 1e-9
        assert r.max() - r.min() < 0.2 * r.mean()


def test_explicit_pairing_and_tags(chambers):
    m1, m2, _ = chambers
    out, rep = connect_meshes(m1, m2, [5], [15], size=1.5, pair="R1:R1,R2:R2", volume_tags=[1, 2, 3], wall_tags=[41, 42])
    assert sorted(set(out.volume_tags.tolist())) == [1, 2, 3]
    assert {41, 42} <= set(out.face_tags.tolist())


def test_cli_connect_meshes(chambers, tmp_path):
    _, _, d = chambers
    out = tmp_path / "heart.vtu"
    rc = main(["connect", "meshes", str(d / "lv.vtu"), str(d / "la.vtu"), "--tags1", "5", "--tags2", "15",
               "--size", "1.2", "--volume-tags", "1,2,3", "-o", str(out)])
    assert rc == 0
    m = read_mesh(out)
    assert sorted(set(m.volume_tags.tolist())) == [1, 2, 3]
    assert tet_mesh_problems(m) == []


def test_cli_ring_count_mismatch_exits_2(chambers, tmp_path, capsys):
    _, _, d = chambers
    out = tmp_path / "o.vtu"
    # base + endocardium of mesh 2 has one ring (the epicardial rim), the annulus two
    rc = main(["connect", "meshes", str(d / "lv.vtu"), str(d / "la.vtu"), "--tags1", "5", "--tags2", "15,16",
               "--size", "1", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert "2 boundary rings" in err and "have 1" in err


def test_cli_open_input_exits_2(chambers, tmp_path, capsys):
    m1, _, d = chambers
    keep = m1.face_tags != 7
    open_mesh = VolumeMesh(m1.points, m1.cells, "tetra", m1.volume_tags, m1.faces[keep], m1.face_tags[keep])
    write_mesh(open_mesh, tmp_path / "open.vtu")
    out = tmp_path / "o.vtu"
    rc = main(["connect", "meshes", str(tmp_path / "open.vtu"), str(d / "la.vtu"), "--tags1", "5", "--tags2", "15",
               "--size", "1", "-o", str(out)])
    assert rc == 2 and not out.exists()
    assert "open" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--tags1", "99", "--tags2", "15"], "tag 99 not on the boundary"),
    (["--tags1", "5", "--tags2", "15", "--pair", "1:3"], "does not exist"),
    (["--tags1", "5", "--tags2", "15", "--wall-tags", "6,50"], "new, distinct"),
])
def test_cli_bad_options_exit_2(chambers, tmp_path, capsys, args, message):
    _, _, d = chambers
    out = tmp_path / "o.vtu"
    rc = main(["connect", "meshes", str(d / "lv.vtu"), str(d / "la.vtu"), *args, "--size", "1", "-o", str(out)])
    assert rc == 2 and not out.exists()
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("shift", [-0.4, 0.4])
def test_concentric_rings_keep_their_labels_when_their_centroids_wander(shift):
    """An annulus' two rings are labelled outer (more points) first whichever way a
    segmentation's jagged borders move their centroids apart, so wall tags given per
    ring pair stay outer/inner (two-chambers: 18 outer, 19 inner)."""
    from cardiomesh_cli.algorithms.surface_connection import connect_rings
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.mesh import Surface

    def circle(n, r, dx):
        t = 2 * np.pi * np.arange(n) / n
        return np.c_[dx + r * np.cos(t), r * np.sin(t), np.zeros(n)]

    outer, inner = circle(40, 12.0, 0.0), circle(28, 8.0, shift)
    band = connect_rings(outer, inner, reverse2=False)
    s = Surface(np.vstack([outer, inner]), band, np.full(len(band), 5, np.int32))
    rings = extract_rings(s)
    assert [r.n_points for r in rings] == [40, 28] and [r.label for r in rings] == ["R1", "R2"]
    # two separate rings still go by centroid
    far = Surface(np.vstack([outer, inner + [40.0, 0, 0]]), band, np.full(len(band), 5, np.int32))
    assert [r.n_points for r in extract_rings(far)] == [40, 28]
