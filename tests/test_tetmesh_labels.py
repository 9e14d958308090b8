"""tetmesh of a label map's surfaces (the package sample seg-heart: each label a closed
flying-edges surface, touching labels sharing faces): one volume per label, every
shared face meshed once as an interface between two volumes, the surface kept."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.samples import generate
from cardiomesh_cli.algorithms.multi_region import label_surfaces, untangle
from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
from cardiomesh_cli.validate import tet_mesh_problems


@pytest.fixture(scope="module")
def heart():
    return generate("seg-heart", voxel=2.0)


@pytest.fixture(scope="module")
def meshed(heart):
    return tetmesh(heart, size=3.0)


def test_label_surfaces_reads_the_shared_faces(heart):
    ls = label_surfaces(heart)
    assert ls is not None
    assert list(ls.labels) == [1, 2, 3, 4, 5]
    # every distinct triangle once: the input minus one copy of each shared face
    assert len(ls.triangles) == heart.n_cells - ls.n_interfaces
    assert ls.n_interfaces > 0 and (ls.sides[:, 0] < ls.sides[:, 1]).all()
    # each label's faces (its own and the interfaces it is on) form a closed manifold surface
    for t in ls.labels:
        info = topology.edge_info(ls.triangles[(ls.sides == t).any(axis=1)])
        assert (info.counts == 2).all(), t


def test_not_a_label_map():
    assert label_surfaces(generate("lv-wall")) is None  # no shared faces
    assert label_surfaces(generate("heart")) is None    # overlapping, not touching


def test_one_volume_per_label_interfaces_shared(heart, meshed):
    m, engine, notes = meshed
    assert engine == "conforming" and "one volume per label" in notes[0]
    assert tet_mesh_problems(m) == []
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert sorted(np.unique(m.volume_tags)) == [6, 7, 8, 9, 10]
    ls = label_surfaces(heart)
    # the volume of each label is what its closed surface encloses (the surface is kept exactly)
    vol = topology.tet_volumes(m.points, m.cells)
    for i, t in enumerate(ls.labels):
        own = heart.triangles[heart.tags == t]
        enclosed = abs(topology.signed_volume(heart.points, own))
        assert vol[m.volume_tags == 6 + i].sum() == pytest.approx(enclosed, rel=1e-9), t
    # the tets are one conforming mesh: an interface face is shared by two tets of different labels
    f = np.sort(m.cells[:, [0, 1, 2, 0, 1, 3, 0, 2, 3, 1, 2, 3]].reshape(-1, 3), axis=1)
    owner = np.repeat(m.volume_tags, 4)
    u, inv, counts = np.unique(f, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    interface = np.flatnonzero(m.face_tags > 10)
    assert len(interface) == ls.n_interfaces
    key = {tuple(r): i for i, r in enumerate(u)}
    for face in np.sort(m.faces[interface[:50]], axis=1):
        g = key[tuple(face)]
        assert counts[g] == 2 and len(set(owner[inv == g])) == 2
    # boundary faces are the labels' own faces, tagged with their label
    assert set(np.unique(m.face_tags[m.face_tags <= 5])) == {1, 2, 3, 4, 5}
    assert any("interface face tags" in n and "between tags 1 and 3" in n for n in notes)


def test_untangle_separates_crossing_labels():
    """At 1.8 mm voxels the labels smoothed on their own cross next to a triple line (a
    corner-sharing fold the self-intersection test leaves out): local smoothing separates
    them, shared faces stay shared."""
    from cardiomesh_cli.algorithms.multi_region import star_crossings
    from cardiomesh_cli.kernels.intersect import self_intersecting_pairs

    s = generate("seg-heart", voxel=1.8)
    ls = label_surfaces(s)
    assert len(star_crossings(s.points, ls.triangles, ls.sides)) > 0
    P, found, moved = untangle(s.points, ls)
    assert found > 0 and 0 < moved < 0.01 * s.n_points
    assert len(self_intersecting_pairs(P, ls.triangles)) == 0
    assert len(star_crossings(P, ls.triangles)) == 0  # also away from the triple lines


def test_raw_flying_edges_labels_untangled_then_meshed():
    """No smoothing at all (the raw voxel staircase of a label map): 46 crossing pairs at
    the triple lines, untangled, then one volume per label, which gmsh accepts."""
    s = generate("seg-heart", voxel=2.0, smoothing=0)
    m, engine, notes = tetmesh(s, size=3.0)
    assert "one volume per label" in notes[0] and "smoothed locally" in notes[0]
    assert sorted(np.unique(m.volume_tags)) == [6, 7, 8, 9, 10]
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []


def test_cli_labels(tmp_path, cli, heart):
    from cardiomesh_cli.io import read_mesh, write_mesh

    src = tmp_path / "heart.vtp"
    write_mesh(heart, src)
    r = cli("tetmesh", src, "-o", tmp_path / "heart.vtu", "--size", "3")
    assert r.code == 0, r.err
    assert "one volume per label" in r.err and "volume tags: 6 = inside of tag 1" in r.err
    m = read_mesh(tmp_path / "heart.vtu")
    assert sorted(np.unique(m.volume_tags)) == [6, 7, 8, 9, 10]
