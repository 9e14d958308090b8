"""tetmesh: conforming (gmsh) and tetwild (fTetWild) engines, tags, sizes, regions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.cli import main
from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.kernels.quality import tet_quality
from cardiomesh_cli.algorithms.tetrahedral_meshing import compare_tag_areas, tetmesh
from cardiomesh_cli.validate import tet_mesh_problems
from cardiomesh_cli.kernels.cells import unique_rows

from conftest import DATA  # noqa: E402  (the session's generated sample data)


@pytest.fixture(scope="module")
def wall():
    return read_mesh(DATA / "lv_ellipsoid_wall.vtp")


def boundary_is_surface(m, s) -> bool:
    """The tets' boundary faces are exactly the input triangles (as vertex sets)."""
    bnd, _ = topology.tet_boundary_faces(m.cells)
    a = np.sort(bnd, axis=1)
    b = np.sort(s.triangles, axis=1)
    return len(a) == len(b) and np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])])


def test_conforming_keeps_surface_and_tags(wall):
    m, engine, _ = tetmesh(wall, size=1.5, engine="auto", volume_tag=8)
    assert engine == "conforming"
    assert np.array_equal(m.points[:wall.n_points], wall.points)      # bit-exact vertices
    assert np.array_equal(m.faces, wall.triangles) and np.array_equal(m.face_tags, wall.tags)
    assert boundary_is_surface(m, wall)
    for t, (a_in, a_out) in compare_tag_areas(wall, m).items():
        assert t in (5, 6, 7) and a_out == pytest.approx(a_in, rel=1e-12)
    vol = topology.tet_volumes(m.points, m.cells)
    assert vol.min() > 0 and vol.sum() == pytest.approx(topology.signed_volume(wall.points, wall.triangles), rel=1e-9)
    assert set(m.volume_tags.tolist()) == {8}
    assert tet_mesh_problems(m) == []
    assert tet_quality(m.points, m.cells).min() > 0.05


def test_conforming_size_controls_interior_and_is_deterministic(wall):
    fine, _, _ = tetmesh(wall, size=1.0, engine="conforming")
    coarse, _, _ = tetmesh(wall, size=3.0, engine="conforming")
    assert fine.n_cells > 2.5 * coarse.n_cells
    again, _, _ = tetmesh(wall, size=1.0, engine="conforming")
    assert np.array_equal(fine.cells, again.cells) and np.array_equal(fine.points, again.points)
    # interior edges follow the requested size
    e = np.sort(fine.cells[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2), axis=1)
    _, _, first = unique_rows(e)
    e = e[first]
    interior = (e >= wall.n_points).all(axis=1)
    L = np.linalg.norm(fine.points[e[interior, 0]] - fine.points[e[interior, 1]], axis=1)
    assert 0.7 < np.median(L) < 1.5


def test_size_array_is_interpolated_inside():
    endo = read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp")
    x = endo.points[:, 0]
    endo.point_data["h"] = np.where(x > 10, 0.7, 2.5)
    m, engine, _ = tetmesh(endo, size_values=endo.point_data["h"], engine="conforming")
    c = m.points[m.cells].mean(axis=1)
    vol = topology.tet_volumes(m.points, m.cells)
    # mean tet volume ~ h^3 / (6 sqrt 2): much smaller near the fine end
    fine_v = vol[c[:, 0] > 14].mean()
    coarse_v = vol[c[:, 0] < 0].mean()
    assert fine_v * 8 < coarse_v
    assert boundary_is_surface(m, endo)


def test_nested_and_separate_regions_get_separate_volume_tags():
    endo = read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp")
    epi = read_mesh(DATA / "lv_ellipsoid_epi_closed.vtp")
    c = endo.points.mean(0)
    inner = c + 0.6 * (endo.points - c)         # strictly inside the epicardium (the endo pokes out of its base)
    far = epi.points + [0.0, 40.0, 0.0]         # a second body side by side
    pts = np.vstack([epi.points, inner, far])
    tris = np.vstack([epi.triangles, endo.triangles + epi.n_points, epi.triangles + epi.n_points + endo.n_points])
    tags = np.concatenate([epi.tags, endo.tags, epi.tags + 10])
    s = Surface(pts, tris, tags)
    m, engine, _ = tetmesh(s, size=2.0, engine="conforming", volume_tag=20)
    assert sorted(set(m.volume_tags.tolist())) == [20, 21, 22]
    v = {t: topology.tet_volumes(m.points, m.cells[m.volume_tags == t]).sum() for t in (20, 21, 22)}
    v_epi = topology.signed_volume(epi.points, epi.triangles)
    v_in = topology.signed_volume(inner, endo.triangles)
    assert v[20] == pytest.approx(v_epi - v_in, rel=1e-9)    # the shell between epi and endo
    assert v[21] == pytest.approx(v_in, rel=1e-9)            # the cavity
    assert v[22] == pytest.approx(v_epi, rel=1e-9)           # the body beside
    # the inner surface is an interface shared by the shell and the cavity
    assert tet_mesh_problems(m) == []


def test_tetwild_transfers_tags_with_areas_within_2_percent(wall):
    m, engine, notes = tetmesh(wall, size=3.0, engine="tetwild", threads=2, max_opt_iter=5)
    assert engine == "tetwild"
    assert set(np.unique(m.face_tags)) == {5, 6, 7}
    for t, (a_in, a_out) in compare_tag_areas(wall, m).items():
        assert a_out == pytest.approx(a_in, rel=0.02), t
    vol = topology.tet_volumes(m.points, m.cells)
    assert vol.min() > 0
    assert vol.sum() == pytest.approx(topology.signed_volume(wall.points, wall.triangles), rel=0.01)
    # the tagged faces are the whole boundary
    assert boundary_is_surface(m, Surface(m.points, m.faces))
    assert tet_mesh_problems(m) == []


def test_cli_tetmesh_writes_tagged_mesh(tmp_path):
    out = tmp_path / "lv.vtu"
    rc = main(["tetmesh", str(DATA / "lv_ellipsoid_wall.vtp"), "--size", "2", "--volume-tag", "8", "-o", str(out)])
    assert rc == 0
    m = read_mesh(out)
    assert set(np.unique(m.volume_tags)) == {8} and set(np.unique(m.face_tags)) == {5, 6, 7}
    assert m.n_faces == read_mesh(DATA / "lv_ellipsoid_wall.vtp").n_cells  # every wall triangle kept
    side = json.loads((tmp_path / "lv.vtu.json").read_text())
    assert "conforming" in json.dumps(side)


def test_cli_tetmesh_records_determinism_by_thread_count(tmp_path):
    """One thread: the same bytes every run (deterministic: true); more threads: gmsh's
    parallel HXT can differ from run to run on large meshes, so the provenance says false."""
    for threads, expected in (("1", True), ("2", False)):
        out = tmp_path / f"t{threads}.vtu"
        assert main(["-q", "tetmesh", str(DATA / "lv_ellipsoid_wall.vtp"), "--size", "3", "--threads", threads,
                     "-o", str(out)]) == 0
        assert json.loads(out.with_name(out.name + ".json").read_text())["provenance"]["deterministic"] is expected


def test_openmp_threads_wait_passively_unless_the_user_says_otherwise():
    """Every cardiomesh process tells OpenMP (gmsh's, libigl's libgomp) to sleep while
    it waits: spinning threads left by one step took the cores of the next (the paper-scale
    pipeline: 53.5 s -> 33.5 s).  Set when the package is imported, before any library
    loads libgomp; a user's OMP_WAIT_POLICY is kept."""
    import os
    import subprocess
    import sys

    code = "import os, cardiomesh_cli; print(os.environ.get('OMP_WAIT_POLICY'))"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "PASSIVE"
    out = subprocess.run([sys.executable, "-c", code], env={**env, "OMP_WAIT_POLICY": "ACTIVE"},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ACTIVE"

def test_cli_auto_uses_tetwild_on_self_intersecting_surface(tmp_path, capsys):
    """Repair cannot fix this one (the endocardium pushed through the wall): auto falls
    back to fTetWild, which changes the tag areas by more than 2 %: exit 2, nothing
    written, unless --allow-tag-area-change."""
    out = tmp_path / "si.vtu"
    args = ["tetmesh", str(DATA / "bad" / "self_intersecting_wall.vtp"), "--size", "3", "--threads", "2", "-o", str(out)]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "area changed" in err and "--allow-tag-area-change" in err and not out.exists()
    rc = main(args + ["--allow-tag-area-change", "60"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "tetwild" in err and "self-intersecting" in err and "repair cannot fix" in err
    m = read_mesh(out)
    assert topology.tet_volumes(m.points, m.cells).min() > 0


def test_cli_envelope_and_rounds_reach_ftetwild(tmp_path, capsys, monkeypatch):
    """--envelope and --optimize-rounds are handed to fTetWild (its epsilon and
    optimisation rounds); values outside their range are refused, exit 2."""
    import cardiomesh_cli.algorithms.tetrahedral_meshing as tm

    seen = {}
    real = tm.tetwild_tetmesh

    def spy(*args, **kw):
        seen.update(kw)
        return real(*args, **kw)

    monkeypatch.setattr(tm, "tetwild_tetmesh", spy)
    out = tmp_path / "si.vtu"
    args = ["tetmesh", str(DATA / "bad" / "self_intersecting_wall.vtp"), "--size", "3", "--threads", "2",
            "--allow-tag-area-change", "60", "-o", str(out)]
    assert main(args + ["--envelope", "0.004", "--optimize-rounds", "3"]) == 0, capsys.readouterr().err
    assert seen == {"epsilon": 0.004, "max_opt_iter": 3}
    assert main(args + ["--envelope", "0.5"]) == 2
    assert "--envelope" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--size-array", "nope"], "no point array"),
    (["--conforming"], "not closed"),
    (["--size", "-1"], "positive"),
])
def test_cli_tetmesh_rejects_bad_input(tmp_path, capsys, args, message):
    src = DATA / ("bad/open_hole.vtp" if "--conforming" in args else "lv_ellipsoid_wall.vtp")
    out = tmp_path / "o.vtu"
    rc = main(["tetmesh", str(src), *args, "-o", str(out)])
    assert rc == 2 and not out.exists()
    assert message in capsys.readouterr().err


def test_packed_key_checks_agree_with_the_row_sort_checks(monkeypatch):
    """The int64-key fast paths of the output checks (surface kept, conformity,
    hanging nodes, orphan faces) report exactly what the row-sorting paths report,
    on a good mesh and on broken ones."""
    from cardiomesh_cli import validate
    from cardiomesh_cli.algorithms import tetrahedral_meshing as volume
    from cardiomesh_cli.errors import MeshError

    m = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    s = Surface(m.points, m.faces, m.face_tags)
    on_bnd = np.flatnonzero(np.isin(m.cells, m.faces).sum(1) >= 3)[0]
    f2 = m.faces.copy()
    f2[0, 0] = f2[5, 1]
    cases = [(m, s)]
    c = m.copy(); c.cells = np.delete(c.cells, on_bnd, 0); c.volume_tags = np.delete(c.volume_tags, on_bnd); cases.append((c, s))
    c = m.copy(); c.cells = np.delete(c.cells, 50, 0); c.volume_tags = np.delete(c.volume_tags, 50); cases.append((c, s))
    c = m.copy(); c.cells = np.vstack([c.cells, c.cells[:3]]); cases.append((c, s))
    c = m.copy(); c.faces = f2; cases.append((c, Surface(m.points, f2, m.face_tags)))
    cases.append((m, Surface(m.points, m.faces[1:], m.face_tags[1:])))

    def run():
        out = []
        for mm, ss in cases:
            try:
                volume._check_surface_kept(mm, ss)
                kept = None
            except MeshError as exc:
                kept = exc.message
            out.append((tet_mesh_problems(mm), kept))
        return out

    fast = run()
    monkeypatch.setattr(volume, "keys_fit", lambda n: False)
    monkeypatch.setattr(validate, "keys_fit", lambda n: False)
    slow = run()
    assert fast == slow
    assert fast[0] == ([], None) and all(p or k for p, k in fast[1:])
    assert "non-conforming" in fast[3][0][0]


def _mean_edge_length_at_vertices(s):
    t = s.triangles
    a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
    length = np.linalg.norm(s.points[a] - s.points[b], axis=1)
    n = s.n_points
    return (np.bincount(a, length, n) + np.bincount(b, length, n)) / (np.bincount(a, minlength=n) + np.bincount(b, minlength=n))


def test_size_array_the_surface_realises_uses_hxt_interpolation_with_the_same_result():
    """A size array the surface already has (a surface remeshed to it) is interpolated by
    HXT itself: about the same tetrahedra as the background view (within 5%), the
    surface kept bit-exactly, the same tags, deterministic with one thread; a size array
    the surface does not realise still goes through the background view."""
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.algorithms.tetrahedral_meshing import conforming_tetmesh, surface_realises_sizes

    s = generate("lv-wall", size=1.5)
    h = _mean_edge_length_at_vertices(s)
    assert surface_realises_sizes(s, h) and not surface_realises_sizes(s, 0.5 * h)
    fast = conforming_tetmesh(s, size_values=h, volume_tag=8)
    slow = conforming_tetmesh(s, size_values=h, volume_tag=8, size_field="background")
    assert abs(fast.n_cells - slow.n_cells) < 0.05 * slow.n_cells
    for m in (fast, slow):
        assert np.array_equal(m.points[:s.n_points], s.points)
        assert np.array_equal(m.faces, s.triangles) and np.array_equal(m.face_tags, s.tags)
        assert boundary_is_surface(m, s) and tet_mesh_problems(m) == []
        assert set(m.volume_tags.tolist()) == {8}
        assert topology.tet_volumes(m.points, m.cells).min() > 0
    again = conforming_tetmesh(s, size_values=h, volume_tag=8)
    assert np.array_equal(fast.cells, again.cells) and np.array_equal(fast.points, again.points)
    finer = conforming_tetmesh(s, size_values=0.5 * h, volume_tag=8)  # auto: the background view
    bg = conforming_tetmesh(s, size_values=0.5 * h, volume_tag=8, size_field="background")
    assert np.array_equal(finer.cells, bg.cells) and finer.n_cells > 2 * fast.n_cells
