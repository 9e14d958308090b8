"""tetmesh auto on defective segmentation-like surfaces (the package sample seg-lv-cavity,
small, remeshed as the README walkthrough does, then damaged by the defect builders of
seg-lv-defects and seg-lv-nonmanifold): what repair can fix is repaired and meshed with
the conforming engine in seconds, not handed to fTetWild; the tag areas are kept."""

from __future__ import annotations

import time

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.samples import generate
from cardiomesh_cli.samples import segmentation as seg
from cardiomesh_cli.algorithms.tetrahedral_meshing import compare_tag_areas, tetmesh
from cardiomesh_cli.validate import tet_mesh_problems

H = 1.5   # remesh size (mm)
TAGS = {seg.CAVITY_WALL, seg.MITRAL_CAP, seg.AORTIC_CAP}


@pytest.fixture(scope="module")
def remeshed():
    from cardiomesh_cli.algorithms.remeshing import remesh_surface

    return remesh_surface(generate("seg-lv-cavity", semi_axis_x=12.0, semi_axis_y=10.0, semi_axis_z=18.0), H)


def damaged(s, defect):
    """``s`` with one defect, as the samples make it: a fold (a wall vertex dragged over
    the wall, scaled to the edge length), one closed fin on a wall edge, or the aortic
    cap written with its own copies of the border vertices."""
    if defect == "fold":
        return seg._add_fold(s, H)
    if defect == "fin":
        return seg._add_fins(s, 1, 2.0)
    return seg._unmerge_cap(s, seg.AORTIC_CAP)


@pytest.mark.parametrize("defect,problem", [("fold", "self-intersecting"), ("fin", "non-manifold"),
                                            ("coincident_vertices", "not closed")])
def test_auto_repairs_then_meshes_conforming(remeshed, defect, problem):
    from cardiomesh_cli.validate import DEFAULT_CHECK, failures

    bad = damaged(remeshed, defect)
    assert any(problem in f for f in failures(bad, list(DEFAULT_CHECK) + ["closed"]))
    t0 = time.perf_counter()
    m, engine, notes = tetmesh(bad, size=2.0)
    elapsed = time.perf_counter() - t0
    assert engine == "conforming"
    assert any("conforming after repair" in n for n in notes)
    assert elapsed < 30.0  # seconds on a shared 2-core machine (fTetWild: minutes)
    assert set(np.unique(m.face_tags)) == TAGS
    for t, (a_in, a_out) in compare_tag_areas(bad, m).items():
        assert abs(a_out / a_in - 1) < 0.02, t
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []


def test_cli_auto_says_it_repaired(remeshed, tmp_path, cli):
    from cardiomesh_cli.io import read_mesh, write_mesh

    src, out = tmp_path / "fold.vtp", tmp_path / "fold.vtu"
    write_mesh(damaged(remeshed, "fold"), src)
    r = cli("tetmesh", src, "-o", out, "--size", "2")
    assert r.code == 0, r.err
    assert "conforming after repair" in r.err and "self-intersecting" in r.err
    m = read_mesh(out)
    assert set(np.unique(m.face_tags)) == TAGS
    assert cli("tetmesh", src, "-o", out, "--force", "--allow-tag-area-change", "-3").code == 2


def test_cli_slivers_remeshed_by_auto_warned_by_conforming(tmp_path, cli):
    """A surface straight from a segmentation has slivers the conforming engine keeps
    (and may spend minutes on, with flat tetrahedra): auto remeshes it first and says so;
    --engine conforming keeps it and warns before it starts."""
    from conftest import icosphere

    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.kernels.quality import triangle_quality

    P, F = icosphere(10.0, 3)
    a, b = int(F[0, 0]), int(F[0, 1])
    m = len(P)
    P = np.vstack([P, P[a] + 0.001 * (P[b] - P[a])])  # split edge a-b right next to a
    rows = []
    for t in F:
        t = [int(x) for x in t]
        if a in t and b in t:
            i = t.index(a)
            if t[(i + 1) % 3] == b:  # (a, b, c)
                c = t[(i + 2) % 3]
                rows += [[a, m, c], [m, b, c]]
            else:  # (b, a, d)
                d = t[(i + 1) % 3]
                rows += [[b, m, d], [m, a, d]]
        else:
            rows.append(t)
    s = Surface(P, np.array(rows), np.ones(len(rows), np.int32))
    assert triangle_quality(s.points, s.triangles).min() < 0.01
    src = tmp_path / "sliver.vtp"
    write_mesh(s, src)
    r = cli("tetmesh", src, "-o", tmp_path / "s.vtu", "--size", "3")
    assert r.code == 0, r.err
    assert "remeshed first" in r.err and "sliver triangles" in r.err and "kept exactly" not in r.err
    r = cli("tetmesh", src, "-o", tmp_path / "c.vtu", "--size", "3", "--engine", "conforming")
    assert r.code == 0, r.err
    assert "sliver triangles" in r.err and "cardiomesh remesh" in r.err


@pytest.mark.parametrize("name", ["seg-lv-cavity", "seg-lv-nonmanifold"])
def test_auto_meshes_raw_segmentation_with_sliver_caps(name):
    """Straight from the sample (no remesh first): the ear-clipped valve caps have needles
    of quality 0.002, all border, no inside point.  gmsh kept them with two flat tetrahedra
    (output refused) after 10 s; auto repairs, remeshes at the size, meshes in seconds."""
    from cardiomesh_cli.kernels.quality import triangle_quality

    s = generate(name, **({"semi_axis_x": 12.0, "semi_axis_y": 10.0, "semi_axis_z": 18.0}
                          if name == "seg-lv-cavity" else {}))
    assert triangle_quality(s.points, s.triangles).min() < 0.02
    t0 = time.perf_counter()
    m, engine, notes = tetmesh(s, size=2.0)
    assert time.perf_counter() - t0 < 30.0
    assert engine == "conforming" and any("remeshed first" in n for n in notes)
    assert set(np.unique(m.face_tags)) == TAGS
    for t, (a_in, a_out) in compare_tag_areas(s, m).items():
        assert abs(a_out / a_in - 1) < 0.02, t
    assert topology.tet_volumes(m.points, m.cells).min() > 0
    assert tet_mesh_problems(m) == []


def test_conforming_refuses_flat_tetrahedra_with_a_hint():
    """The conforming engine asked for explicitly keeps the slivers; when gmsh needs flat
    tetrahedra for them the error says so and names the fix (not 'inverted, repair')."""
    from cardiomesh_cli.errors import MeshError

    s = generate("seg-lv-cavity", semi_axis_x=12.0, semi_axis_y=10.0, semi_axis_z=18.0)
    with pytest.raises(MeshError) as exc:
        tetmesh(s, size=2.0, engine="conforming")
    assert "flat tetrahedra" in exc.value.message and "remesh" in (exc.value.hint or "")
    assert exc.value.param == "engine"


def test_cli_warns_that_a_staircase_surface_is_kept(tmp_path, cli):
    """The conforming engine keeps a staircased surface's triangles, voxel steps and all: the 1 mm
    staircased lv-wall gave 18,400 tetrahedra at --size 1.5 and 18,415 at 3.  tetmesh says so and
    names the remesh that gives a smooth boundary; the smooth sample meshes without the warning."""
    from cardiomesh_cli.io import read_mesh, write_mesh

    for name, kw, warned in (("stair", {"staircase": 1.0}, True), ("smooth", {}, False)):
        src = tmp_path / f"{name}.vtp"
        write_mesh(generate("lv-wall", **kw), src)
        r = cli("tetmesh", src, "--size", 3, "-o", tmp_path / f"{name}.vtu")
        assert r.code == 0, r.err
        assert ("staircase" in r.err and "cardiomesh remesh IN --size 3" in r.err) == warned
        m = read_mesh(tmp_path / f"{name}.vtu")
        assert tet_mesh_problems(m) == []
    # a staircase that auto remeshes first (its slivers) keeps no staircase: no warning (it
    # was said, and the staircase test run, on the input before the engine was known)
    src = tmp_path / "defects.vtp"
    write_mesh(generate("seg-lv-defects"), src)
    r = cli("tetmesh", src, "--size", 3, "-o", tmp_path / "defects.vtu")
    assert r.code == 0, r.err
    assert "remeshed first" in r.err and "staircase" not in r.err
