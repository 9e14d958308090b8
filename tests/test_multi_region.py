"""The sliver pockets at a label map's triple lines (multi_region.pocket_flips).

seg-heart at 1.5 mm voxels (and the default 1 mm) has, where the outsides of two labels
meet next to their shared interface, a sub-voxel gap of the outside bounded by one
tetrahedron's faces (two of one label, one of the other): smoothed, it folds inside out,
the labels' faces crossing at a shared corner, and no local smoothing separates them.
Filled (an edge flip in one label's surface), the labels mesh as one conforming mesh."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.algorithms.multi_region import (_crossings, _winding_label, label_surfaces, pocket_flips,
                                                    separate_labels, untangle)
from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
from cardiomesh_cli.errors import MeshError
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.samples import generate
from cardiomesh_cli.validate import tet_mesh_problems


@pytest.fixture(scope="module")
def heart():
    return generate("seg-heart", voxel=1.5)


def _label_faces(ls, t):
    """Label ``t``'s closed surface, wound outward from it."""
    m = (ls.sides == t).any(axis=1)
    tri = ls.triangles[m].copy()
    flip = _winding_label(ls.sides[m]) != t
    tri[flip] = tri[flip][:, ::-1]
    return tri


def test_smoothing_alone_does_not_undo_the_fold(heart):
    ls = label_surfaces(heart)
    assert len(_crossings(heart.points, ls.triangles, ls.sides)) > 0
    with pytest.raises(MeshError, match="did not separate them"):
        untangle(heart.points, ls)


def test_pocket_flips_keep_every_label_closed(heart):
    """Every pocket flipped (not only at crossings): each label stays closed, manifold and
    consistently wound outward, its volume changed by the pockets' (tiny) volumes."""
    ls = label_surfaces(heart)
    out, k = pocket_flips(ls, np.arange(len(ls.triangles)))
    assert k > 0
    assert len(out.triangles) == len(ls.triangles) - k
    assert out.n_interfaces == ls.n_interfaces + k
    for t in ls.labels:
        tri = _label_faces(out, t)
        info = topology.edge_info(tri)
        assert (info.counts == 2).all() and not info.inconsistent.any(), t
        before = topology.signed_volume(heart.points, _label_faces(ls, t))
        after = topology.signed_volume(heart.points, tri)
        # (all 34 sub-voxel pockets of the sample: ~1 mm3 of 52 000 at most)
        assert before > 0 and abs(after - before) < 1e-4 * before, t
    # the labels' own faces and interfaces as one set: every distinct triangle once
    keys = np.sort(out.triangles, axis=1)
    assert len(np.unique(keys, axis=0)) == len(keys)


def test_fold_separated_then_one_conforming_mesh(heart):
    ls = label_surfaces(heart)
    P, out, found, moved, flipped = separate_labels(heart.points, ls)
    assert found > 0 and flipped > 0 and moved < 0.01 * heart.n_points
    assert len(_crossings(P, out.triangles, out.sides)) == 0

    m, engine, notes = tetmesh(heart, size=3.0)
    assert engine == "conforming" and "one volume per label" in notes[0], notes
    assert "sliver pocket" in notes[0]
    assert tet_mesh_problems(m) == []
    vol = topology.tet_volumes(m.points, m.cells)
    assert vol.min() > 0
    assert sorted(np.unique(m.volume_tags)) == [6, 7, 8, 9, 10]
    for i, t in enumerate(ls.labels):
        # each label's tets fill what its (flipped, locally smoothed) surface encloses ...
        mine = vol[m.volume_tags == 6 + i].sum()
        enclosed = topology.signed_volume(m.points, _label_faces(out, t))
        assert mine == pytest.approx(enclosed, rel=1e-9), t
        # ... which is the input label's volume within 0.05%
        given = abs(topology.signed_volume(heart.points, heart.triangles[heart.tags == t]))
        assert mine == pytest.approx(given, rel=5e-4), t
    # conforming: no face in more than two tets, the interfaces in exactly two of different labels
    f = np.sort(m.cells[:, [0, 1, 2, 0, 1, 3, 0, 2, 3, 1, 2, 3]].reshape(-1, 3), axis=1)
    u, inv, counts = np.unique(f, axis=0, return_inverse=True, return_counts=True)
    assert counts.max() == 2
    interface = np.sort(m.faces[m.face_tags > 10], axis=1)
    assert len(interface) == out.n_interfaces
    row = {tuple(r): i for i, r in enumerate(u)}
    owner = np.repeat(m.volume_tags, 4)
    inv = inv.reshape(-1)
    for face in interface[:: max(1, len(interface) // 40)]:
        g = row[tuple(face)]
        assert counts[g] == 2 and len(set(owner[inv == g])) == 2


def test_default_heart_separated():
    """The default sample (1 mm voxels): its folds are separated (before: 2 crossing pairs
    left, the labels meshed apart)."""
    s = generate("seg-heart")
    ls = label_surfaces(s)
    P, out, found, moved, flipped = separate_labels(s.points, ls)
    assert found > 0 and flipped > 0 and moved < 0.01 * s.n_points
    assert len(_crossings(P, out.triangles, out.sides)) == 0
