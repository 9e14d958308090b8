"""Overlapping closed chambers (the ``heart`` sample: seven closed surfaces that touch and
interpenetrate, as whole-heart templates give them) resolved into a label map and meshed
as one conforming multi-region mesh (algorithms.overlaps, tetmesh --resolve-overlaps and
auto)."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.algorithms import overlaps
from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.samples import generate
from cardiomesh_cli.validate import tet_mesh_problems

TAGS = [1, 2, 3, 4, 5, 6, 7]


@pytest.fixture(scope="module")
def heart():
    return generate("heart", size=4.0)


@pytest.fixture(scope="module")
def heart_file(heart, tmp_path_factory):
    from cardiomesh_cli.io import write_mesh

    p = tmp_path_factory.mktemp("ovl") / "heart.vtp"
    write_mesh(heart, p)
    return p


def test_the_heart_is_overlapping_chambers(heart):
    ch = overlaps.overlapping_chambers(heart)
    assert ch is not None and ch.tags == TAGS
    assert (ch.volumes > 1e4).all()
    # a clean single surface, and a label map, are not
    assert overlaps.overlapping_chambers(generate("lv-wall")) is None


def test_auto_meshes_the_overlaps_as_one_multi_region_mesh(heart):
    m, engine, notes = tetmesh(heart, size=4.0)
    assert engine == "conforming"
    assert notes[0].startswith("engine: conforming on the overlaps resolved")
    assert any(n.startswith("overlaps resolved: 7 closed chambers") for n in notes)
    assert sorted(np.unique(m.volume_tags)) == [8, 9, 10, 11, 12, 13, 14]
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []
    # boundary faces keep the chambers' tags, the interfaces get tags after the volume tags
    assert set(TAGS) <= set(np.unique(m.face_tags).tolist())
    assert all(f"tag {t} volume:" in " ".join(notes) for t in TAGS)


def test_volumes_close_to_the_resolved_regions(heart):
    m, notes, vol = overlaps.overlap_tetmesh(heart, 2.0, size=4.0)
    tv = topology.tet_volumes(m.points, m.cells)
    assert sorted(vol) == TAGS
    for k, t in enumerate(TAGS):
        enclosed, resolved, meshed = vol[t]
        assert meshed == pytest.approx(float(tv[m.volume_tags == 8 + k].sum()))
        assert abs(meshed - resolved) < 0.02 * resolved, t          # Taubin shrinks a little
        assert resolved < enclosed * 1.03, t                         # only the voxels' error added
    # the overlaps are given away: the LV myocardium loses what the RV and the LV pool take
    assert vol[1][1] < 0.9 * vol[1][0]


def test_priority_decides_who_keeps_an_overlap(heart):
    ch = overlaps.chambers(heart)
    default = overlaps.resolve(heart, ch, 2.0)
    lv_first = overlaps.resolve(heart, ch, 2.0, priority=[3])
    i_lv, i_myo = ch.tags.index(3), ch.tags.index(1)
    assert lv_first.kept[i_lv] > default.kept[i_lv]
    assert lv_first.kept[i_myo] < default.kept[i_myo]
    assert lv_first.order[0] == i_lv


def test_cli_explicit_and_auto(cli, heart_file, tmp_path):
    r = cli("tetmesh", heart_file, "-o", tmp_path / "a.vtu", "--size", "4", "--resolve-overlaps", "2",
            "--overlap-priority", "3")
    assert r.code == 0, r.err
    lines = [ln for ln in r.err.splitlines() if "overlaps resolved:" in ln]
    assert len(lines) == 1 and "priority 3," in lines[0]
    assert "error" not in r.err
    r = cli("tetmesh", heart_file, "-o", tmp_path / "b.vtu", "--size", "4")
    assert r.code == 0, r.err
    assert r.err.count("overlaps resolved:") == 1 and "engine: tetwild" not in r.err


@pytest.mark.parametrize("args, says", [
    (["--resolve-overlaps", "0"], "--resolve-overlaps': value 0.0 must be positive"),
    (["--resolve-overlaps", "-1"], "--resolve-overlaps': value -1.0 must be positive"),
    (["--resolve-overlaps", "nan"], "--resolve-overlaps"),
    (["--resolve-overlaps", "inf"], "--resolve-overlaps"),
    (["--resolve-overlaps", "abc"], "--resolve-overlaps"),
    (["--resolve-overlaps", "0.001"], "more than --max-elements"),
    (["--resolve-overlaps", "40"], "--resolve-overlaps 40 is too coarse"),
    (["--resolve-overlaps", "2", "--engine", "tetwild"], "contradicts"),
    (["--resolve-overlaps", "2", "--overlap-priority", "3,3"], "--overlap-priority lists a tag twice"),
    (["--resolve-overlaps", "2", "--overlap-priority", "x"], "--overlap-priority must be"),
    (["--resolve-overlaps", "2", "--overlap-priority", "99"], "--overlap-priority names tag 99"),
])
def test_cli_hostile_values(cli, heart_file, tmp_path, args, says):
    r = cli("tetmesh", heart_file, "-o", tmp_path / "x.vtu", "--size", "4", *args)
    assert r.code == 2, r.err
    errors = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and says in errors[0], r.err
    assert "Traceback" not in r.err
    assert not (tmp_path / "x.vtu").exists()


def test_cli_auto_priority_mistake_is_an_error_not_a_fallback(cli, heart_file, tmp_path):
    """auto with a priority naming no chamber: exit 2 at once (not fTetWild for minutes)."""
    r = cli("tetmesh", heart_file, "-o", tmp_path / "x.vtu", "--size", "4", "--overlap-priority", "42")
    assert r.code == 2
    errors = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "--overlap-priority names tag 42" in errors[0]


def test_cli_an_open_chamber_is_refused(cli, heart, tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.mesh import Surface

    cup = generate("lv-endo-open")
    s = Surface(np.vstack([heart.points, cup.points + [200.0, 0.0, 0.0]]),
                np.vstack([heart.triangles, cup.triangles + heart.n_points]),
                np.concatenate([heart.tags, np.full(cup.n_cells, 8, np.int32)]))
    write_mesh(s, tmp_path / "open.vtp")
    r = cli("tetmesh", tmp_path / "open.vtp", "-o", tmp_path / "x.vtu", "--size", "4", "--resolve-overlaps", "2")
    assert r.code == 2
    errors = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "tag 8's surface is not closed" in errors[0]


def test_staircased_chambers(heart):
    """Each chamber staircased apart (as chambers segmented one by one at 1.5 mm voxels
    and overlapping, the staircase off the resolution's 2 mm grid): one mesh as well."""
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.samples.segmentation import staircase

    n, lab = topology.triangle_components(heart.n_points, heart.triangles)
    parts = []
    for c in range(n):
        used, inv = np.unique(heart.triangles[lab == c], return_inverse=True)
        parts.append(staircase(Surface(heart.points[used], inv.reshape(-1, 3), heart.tags[lab == c]), 1.5, 5))
    offs = np.cumsum([0] + [p.n_points for p in parts])[:-1]
    s = Surface(np.vstack([p.points for p in parts]), np.vstack([p.triangles + o for p, o in zip(parts, offs)]),
                np.concatenate([p.tags for p in parts]))
    m, engine, notes = tetmesh(s, size=4.0)
    assert notes[0].startswith("engine: conforming on the overlaps resolved")
    assert sorted(np.unique(m.volume_tags)) == [8, 9, 10, 11, 12, 13, 14]
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []
