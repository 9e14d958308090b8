"""cardiomesh run: spec checking (exit 2 before anything runs), in-memory steps,
saved outputs only, third-party commands as steps."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import DATA, ROOT

WALL = DATA / "lv_ellipsoid_wall.vtp"
SOUP = DATA / "bad" / "duplicate_vertices.vtp"


def write_spec(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


BASIC = f"""
name: basic
vars:
  data: {DATA}
  factor: 2
steps:
  - id: fixed
    run: repair
    in: ${{data}}/bad/duplicate_vertices.vtp
  - id: big
    run: convert
    in: "@fixed"
    with: {{scale: "${{factor}}"}}
    save: big.vtp
  - id: gmsh
    run: convert
    in: "@big"
    with: {{msh-version: "2.2"}}
    save: big.msh
"""


def test_pipeline_runs_in_memory_and_saves_only_the_kept_outputs(cli, tmp_path, monkeypatch):
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.io import read_mesh, vtkio

    calls = []
    real = vtkio.write_vtk
    monkeypatch.setattr(vtkio, "write_vtk", lambda m, p, f=None: (calls.append(Path(p)), real(m, p, f))[1])
    spec = write_spec(tmp_path, BASIC)
    out = tmp_path / "out"
    r = cli("run", spec, "-o", out, "--set", "factor=3")
    assert r.code == 0, r.err
    # progress names the steps; messages never show the temporary work folder
    assert "step 1/3 fixed (repair)" in r.err and "step 3/3 gmsh (convert)" in r.err
    assert ".cardiomesh-run" not in r.err
    assert sorted(p.name for p in out.iterdir()) == ["big.msh", "big.msh.json", "big.vtp", "big.vtp.json"]
    # only the saved VTP went through the VTK writer: the repaired intermediate stayed in memory
    assert len(calls) == 1 and calls[0].parent == out
    src = read_mesh(SOUP)
    big = read_mesh(out / "big.vtp")
    # repaired (merged vertices: closed) and scaled by 3 (volume x 27)
    assert big.n_points == read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp").n_points and big.n_cells == src.n_cells
    assert (topology.edge_info(big.triangles).counts == 2).all()
    base = read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp")  # the soup's source, before its vertices were split
    fixed_vol = topology.signed_volume(base.points, base.triangles)
    assert topology.signed_volume(big.points, big.triangles) == pytest.approx(27 * fixed_vol, rel=0.01)
    msh = read_mesh(out / "big.msh")
    assert np.allclose(msh.points, big.points) and (msh.triangles == big.triangles).all()
    assert (out / "big.msh").read_text().startswith("$MeshFormat\n2.2")


def test_pipeline_result_equals_the_commands_run_one_by_one(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    spec = write_spec(tmp_path, BASIC)
    assert cli("run", spec, "-o", tmp_path / "p").code == 0
    a, b = tmp_path / "a.vtp", tmp_path / "b.vtp"
    assert cli("repair", SOUP, "-o", a).code == 0
    assert cli("convert", a, b, "--scale", "2").code == 0
    x, y = read_mesh(tmp_path / "p" / "big.vtp"), read_mesh(b)
    assert (x.points == y.points).all() and (x.triangles == y.triangles).all()


def test_dry_run_prints_the_plan_and_writes_nothing(cli, tmp_path):
    spec = write_spec(tmp_path, BASIC)
    out = tmp_path / "out"
    r = cli("run", spec, "-o", out, "--dry-run")
    assert r.code == 0, r.err
    for word in ("fixed", "repair", "big", "convert", "big.msh", "--scale"):
        assert word in r.out
    assert not out.exists()
    r = cli("run", spec, "--dry-run", "--json", "--set", "factor=5")
    plan = r.json()
    assert [s["id"] for s in plan["steps"]] == ["fixed", "big", "gmsh"]
    assert plan["steps"][1]["inputs"] == ["@fixed"] and plan["steps"][1]["options"] == {"scale": "5"}
    assert plan["steps"][2]["save"] == {"output": "big.msh"}


@pytest.mark.parametrize("mutation, expect", [
    (("run: convert\n    in: \"@big\"", "run: convertt\n    in: \"@big\""), ["unknown command 'convertt'", "repair", "convert"]),
    (("msh-version: \"2.2\"", "msh-versio: \"2.2\""), ["unknown option 'msh-versio'", "msh-version", "scale", "drop-tags"]),
    (("bad/duplicate_vertices.vtp", "bad/no_such_file.vtp"), ["file not found", "no_such_file.vtp"]),
    (("in: \"@fixed\"", "in: \"@gmsh\""), ["@gmsh refers to a later step"]),
    (("in: \"@fixed\"", "in: \"@nothing\""), ["@nothing refers to no earlier step", "earlier steps: fixed"]),
    (("\"${factor}\"", "\"${factr}\""), ["unknown variable ${factr}", "factor"]),
    (("in: \"@fixed\"", "in: @fixed"), ["not valid YAML", "quote references"]),
    (("with: {scale: \"${factor}\"}", "with: {scale: abc}"), ["step 2 (big: convert)", "scale"]),
    (("with: {scale: \"${factor}\"}", "with: {output: x.vtp}"), ["is an output"]),
    (("  - id: gmsh", "  - id: big"), ["step id 'big' is used twice"]),
])
def test_bad_spec_exits_2_naming_the_problem_before_anything_runs(cli, tmp_path, mutation, expect):
    old, new = mutation
    assert old in BASIC
    spec = write_spec(tmp_path, BASIC.replace(old, new, 1))
    out = tmp_path / "out"
    r = cli("run", spec, "-o", out)
    assert r.code == 2, r.err
    line = r.err.strip().splitlines()[-1]
    assert line.startswith("error: ") and str(spec) in line
    for word in expect:
        assert word in line, line
    assert "repair" not in r.err.split("error:")[0] or "merged" not in r.err  # step 1 never ran
    assert not out.exists() or not any(out.iterdir())


def test_unknown_set_variable_and_malformed_set(cli, tmp_path):
    spec = write_spec(tmp_path, BASIC)
    r = cli("run", spec, "--set", "nope=1", "--dry-run")
    assert r.code == 2 and "no variable 'nope'" in r.err and "factor" in r.err
    r = cli("run", spec, "--set", "factor", "--dry-run")
    assert r.code == 2 and "KEY=VALUE" in r.err


def test_failing_step_writes_nothing_and_names_the_step(cli, tmp_path):
    spec = write_spec(tmp_path, f"""
steps:
  - id: first
    run: convert
    in: {WALL}
    save: first.vtp
  - id: broken
    run: repair
    in: {DATA}/bad/self_intersecting_wall.vtp
    save: fixed.vtp
""")
    out = tmp_path / "out"
    r = cli("run", spec, "-o", out)
    assert r.code == 2
    line = r.err.strip().splitlines()[-1]
    assert "step 2 (broken: repair)" in line and "self-intersect" in line
    # all or nothing: the first step's saved output is not written either, and no work folder is left
    assert list(out.iterdir()) == []


def test_saved_output_may_not_overwrite_a_pipeline_input(cli, tmp_path):
    src = tmp_path / "wall.vtp"
    src.write_bytes(WALL.read_bytes())
    spec = write_spec(tmp_path, f"steps:\n  - run: convert\n    in: {src}\n    save: wall.vtp\n")
    r = cli("run", spec, "-o", tmp_path)
    assert r.code == 2 and "overwrite a pipeline input" in r.err
    assert src.read_bytes() == WALL.read_bytes()


def test_variables_nest_and_spec_dir_is_builtin(cli, tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "wall.vtp").write_bytes(WALL.read_bytes())
    spec = write_spec(tmp_path, """
vars:
  root: ${spec_dir}/in
  subject: wall
  file: ${root}/${subject}.vtp
steps:
  - run: convert
    in: ${file}
    save: ${subject}.msh
""")
    r = cli("run", spec, "-o", tmp_path / "o")
    assert r.code == 0, r.err
    assert (tmp_path / "o" / "wall.msh").is_file()


@pytest.fixture(scope="module")
def hello_path(tmp_path_factory):
    pkg = ROOT / "tests" / "thirdparty" / "cardiomesh-hello"
    if not pkg.is_dir():
        pytest.fail("tests/thirdparty/cardiomesh-hello is missing")
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(pkg)], check=True, capture_output=True,
                   cwd=tmp_path_factory.mktemp("build"))
    return target


def test_third_party_command_is_a_pipeline_step(hello_path, tmp_path):
    from cardiomesh_cli.io import read_mesh

    spec = write_spec(tmp_path, f"""
name: thirdparty
steps:
  - id: scaled
    run: hello scale
    in: {WALL}
    with: {{factor: 1.5}}
  - run: hello.scale
    in: "@scaled"
    with: {{factor: 2}}
    save: big.vtu
""")
    env = dict(os.environ, PYTHONPATH=str(hello_path) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "run", str(spec), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    a, b = read_mesh(WALL), read_mesh(tmp_path / "o" / "big.vtu")
    assert np.allclose(b.points, a.points * 3.0) and (b.tags == a.tags).all()
    rec = json.loads((tmp_path / "o" / "big.vtu.json").read_text())["provenance"]["step"]
    assert rec["command"] == "hello scale" and rec["options"] == {"factor": 2}
    assert rec["upstream"][0]["options"] == {"factor": 1.5}
    # an unknown option of the third-party command lists that command's options
    bad = write_spec(tmp_path, spec.read_text().replace("factor: 2", "fator: 2"), "bad.yaml")
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "run", str(bad), "--dry-run"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "unknown option 'fator'" in r.stderr and "factor" in r.stderr


def test_packaged_pipelines_parse(cli):
    """Every packaged pipeline is a valid spec against the installed commands, reads
    no file (its inputs are samples), and loads by name as by path."""
    from cardiomesh_cli.pipeline import load_pipeline, packaged_pipelines

    packaged = packaged_pipelines()
    assert set(packaged) == {"lv-muscle", "biventricular", "left-heart", "two-chambers"}
    for name, spec in packaged.items():
        pipe = load_pipeline(name)
        assert pipe.saved, name
        assert pipe.input_files() == [], (name, pipe.input_files())
        assert [s.id for s in load_pipeline(spec).steps] == [s.id for s in pipe.steps]


def test_run_list_and_unknown_name(cli, tmp_path):
    r = cli("run", "--list")
    assert r.code == 0
    lines = r.out.strip().splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["biventricular", "left-heart", "lv-muscle", "two-chambers"]
    assert all(len(ln.split(": ", 1)[1]) > 20 for ln in lines)
    r = cli("run", "no-such-pipeline", "-o", tmp_path / "o")
    assert r.code == 2 and r.err.count("error:") == 1 and "biventricular" in r.err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- the paper's pipelines


def _areas(mesh):
    from cardiomesh_cli.kernels import topology

    s = mesh if not hasattr(mesh, "face_tags") else mesh.boundary_surface()
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


def _ring_length(path, between):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.kernels.topology import triangle_areas  # noqa: F401

    s = read_mesh(path)
    t1, t2 = between
    sub = s.select_cells(np.isin(s.tags, [t1]))
    rings = extract_rings(sub)
    return sum(r.perimeter for r in rings if np.allclose(r.points[:, 2], 12.0))


def test_paper_biventricular_tagging_and_sizing(cli, tmp_path):
    """Section 3.2 on the sample wall: annulus bands of half-width sigma around the two
    valve rings, connectivity splits the rest into epicardium and the two endocardia,
    per-tag sizes, smoothing, and a conforming tetrahedral mesh with every tag."""
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    out = tmp_path / "biv"
    r = cli("run", "biventricular", "-o", out)
    assert r.code == 0, r.err
    src = read_mesh(DATA / "biv_wall.vtp")
    orig = _areas(src)
    sized = read_mesh(out / "biv_sized.vtp")
    tets = read_mesh(out / "biv_tets.vtu")
    a = _areas(tets)
    assert set(a) == {1, 11, 12, 21, 22}
    # remeshing kept every tag region (borders within the Hausdorff distance)
    assert _areas(sized) == pytest.approx(a, rel=0.02)
    surf = read_mesh(out / "biv_surface.vtp")
    assert _areas(surf) == pytest.approx(a, rel=1e-9) and surf.n_cells == tets.n_faces
    # ... and its edges follow the smoothed size field hhat
    e = np.unique(np.sort(surf.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    length = np.linalg.norm(surf.points[e[:, 0]] - surf.points[e[:, 1]], axis=1)
    target = surf.point_data["hhat"][e].mean(1)
    assert 0.75 < np.median(length / target) < 1.25
    assert surf.n_cells > 2 * sized.n_cells  # hhat is finer than the input triangles
    mv_len, tv_len = _ring_length(DATA / "biv_wall.vtp", (3, 2)), _ring_length(DATA / "biv_wall.vtp", (4, 2))
    sigma = 1.0
    # each annulus band is 2 sigma wide along its ring
    assert a[11] == pytest.approx(2 * sigma * mv_len, rel=0.05)
    assert a[12] == pytest.approx(2 * sigma * tv_len, rel=0.05)
    # LV (22) and RV (21) endocardium: the original tags minus the band's half on their side
    assert a[22] == pytest.approx(orig[3] - sigma * mv_len, rel=0.01)
    assert a[21] == pytest.approx(orig[4] - sigma * tv_len, rel=0.01)
    # epicardium + base: everything else
    assert a[1] == pytest.approx(orig[1] + orig[2] - sigma * (mv_len + tv_len), rel=0.01)
    assert sum(a.values()) == pytest.approx(sum(orig.values()), rel=0.005)
    # sizes: thickness-based on the epicardium within [0.5, 3], constant 0.75 on the annuli
    # before smoothing, hhat smooth and within [min h, max h]
    h, hhat = sized.point_data["h"], sized.point_data["hhat"]
    ann = np.unique(sized.triangles[np.isin(sized.tags, [11, 12])])
    assert np.allclose(h[ann], 0.75)
    epi_only = np.setdiff1d(np.unique(sized.triangles[sized.tags == 1]),
                            np.unique(sized.triangles[sized.tags != 1]))
    assert np.allclose(h[epi_only], np.clip(0.5 * sized.point_data["thickness"][epi_only], 0.5, 3.0))
    assert h.min() >= 0.3 - 1e-12 and h.max() <= 3.0 + 1e-12
    assert hhat.min() >= h.min() - 1e-12 and hhat.max() <= h.max() + 1e-12
    # the volume mesh: one volume tag, conforming, nothing inverted, wall volume kept
    assert set(map(int, tets.volume_tags)) == {100}
    assert failures(tets, ["no_inverted", "conforming", "tagged"]) == []
    # the final fibres step: LDRB with the annuli as the base, LV 22, RV 21
    fib = read_mesh(out / "biv_fibres.vtu")
    assert fib.n_points == tets.n_points
    for k in ("fiber", "sheet", "normal"):
        assert np.abs(np.linalg.norm(fib.point_data[k], axis=1) - 1).max() < 1e-10
    from cardiomesh_cli.kernels.topology import tet_volumes

    assert tet_volumes(tets.points, tets.cells).sum() == pytest.approx(59712, rel=0.01)
    assert failures(surf, ["closed", "manifold", "no_self_intersections"]) == []


def test_paper_two_chambers_mesh_connection(cli, tmp_path):
    """Section 2.4.1 / Fig. 11: two chambers joined at their annuli — conforming, three
    volume tags, every original surface tag kept, one wall per ring pair."""
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.topology import tet_boundary_faces, tet_volumes
    from cardiomesh_cli.validate import failures

    out = tmp_path / "two"
    r = cli("run", "two-chambers", "-o", out)
    assert r.code == 0, r.err
    lv, la, m = (read_mesh(out / n) for n in ("lv_tets.vtu", "la_tets.vtu", "two_chambers.vtu"))
    assert failures(m, ["no_inverted", "conforming", "tagged"]) == []
    vt = m.volume_tags
    assert sorted(map(int, np.unique(vt))) == [8, 9, 10]
    vol = tet_volumes(m.points, m.cells)
    # the chambers are carried over unchanged; the connecting tissue fills the 3 mm gap
    assert (vt == 8).sum() == lv.n_cells and (vt == 9).sum() == la.n_cells
    assert vol[vt == 8].sum() == pytest.approx(tet_volumes(lv.points, lv.cells).sum(), rel=1e-9)
    assert vol[vt == 8].sum() == pytest.approx(6031, rel=0.01)  # the sample wall's volume
    assert vol[vt == 10].sum() > 0
    a = _areas(m)
    assert set(a) >= {5, 6, 7, 15, 16, 17, 18, 19}
    for t in (6, 7):
        assert a[t] == pytest.approx(_areas(lv)[t], rel=1e-9)
    for t in (16, 17):
        assert a[t] == pytest.approx(_areas(la)[t], rel=1e-9)
    # the joined mesh is one closed body: the annuli became interfaces inside it
    outer, bad = tet_boundary_faces(m.cells)
    assert bad.size == 0
    key = {tuple(sorted(f)) for f in outer.tolist()}
    for t in (5, 15):
        faces = m.faces[m.face_tags == t]
        assert not any(tuple(sorted(f)) in key for f in faces.tolist()), t
    for t in (6, 7, 16, 17, 18, 19):
        faces = m.faces[m.face_tags == t]
        assert all(tuple(sorted(f)) in key for f in faces.tolist()), t
    # Fig. 11 (right): the fluid mesh of the inner surfaces 6, 16, 19 — closed without
    # caps (both chambers are cups), conforming with the muscle: its boundary triangles
    # are the muscle's inner boundary triangles, vertex coordinates bit-identical
    from cardiomesh_cli.kernels import topology

    cav = read_mesh(out / "cavity.vtp")
    assert failures(cav, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
    fluid = read_mesh(out / "fluid.vtu")
    assert failures(fluid, ["no_inverted", "conforming", "tagged"]) == []
    assert set(map(int, fluid.volume_tags)) == {20} and set(map(int, fluid.face_tags)) == {6, 16, 19}

    def tri_keys(points, tris):
        c = points[tris]                                   # (n, 3, 3) exact coordinates
        c = np.sort(c.view([("x", float), ("y", float), ("z", float)]).reshape(len(tris), 3), axis=1)
        return {r.tobytes() for r in c}

    inner = m.faces[np.isin(m.face_tags, [6, 16, 19])]
    assert all(tuple(sorted(f)) in key for f in inner.tolist())   # on the muscle's boundary
    fb, bad = topology.tet_boundary_faces(fluid.cells)
    assert bad.size == 0 and len(fb) == len(inner) == fluid.n_faces
    assert tri_keys(fluid.points, fb) == tri_keys(m.points, inner)
    for t in (6, 16, 19):  # tag by tag, too
        assert tri_keys(fluid.points, fluid.faces[fluid.face_tags == t]) == \
            tri_keys(m.points, m.faces[m.face_tags == t]), t
    # the blood pool: what the closed inner surface encloses, all of it meshed
    assert topology.tet_volumes(fluid.points, fluid.cells).sum() == pytest.approx(
        abs(topology.signed_volume(cav.points, cav.triangles)), rel=1e-9)
    # fluid and muscle touch only on that wall: every fluid vertex is a wall's thickness
    # away from the muscle's outer surfaces
    from cardiomesh_cli.kernels.distance import point_surface_distance

    outer_wall = m.boundary_surface()
    outer_wall = outer_wall.select_cells(np.isin(outer_wall.tags, [7, 17, 18]))  # epicardia, outer wall
    used = fluid.points[np.unique(fluid.cells)]
    assert len(used) == fluid.n_points
    d, _, _ = point_surface_distance(used, outer_wall.points, outer_wall.triangles)
    assert d.min() > 1.0


def test_paper_left_heart_fluid(cli, tmp_path):
    """Section 3.3 / Fig. 16: LV + aortic root by surface-connection (the band also caps
    the mitral part of the LV's single orifice), band remeshed, LV and AR told apart by
    connectivity, the mitral orifice reopened by an exact signed-distance clip, the atrium
    connected to the new ring, the aortic outlet capped, bands remeshed, fluid mesh."""
    from cardiomesh_cli.kernels import quality, topology
    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels.distance import point_surface_distance
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.validate import failures

    out = tmp_path / "lh"
    r = cli("run", "left-heart", "-o", out)
    assert r.code == 0, r.err
    surface_ok = ["manifold", "oriented", "no_self_intersections"]
    lv = samples.generate("lv-open", r_short=10, r_long=22, size=1.5)
    ar = samples.generate("tube", radius=3, length=15, size=1.0)
    la = samples.generate("atrium-open", r_short=5.5, r_long=8, cut=6, size=1.0)
    n_lv, n_ar = len(extract_rings(lv)[0].vertices), len(extract_rings(ar)[0].vertices)

    # b) LV + AR: one band of n1 + n2 triangles, inputs kept; the LV orifice is closed
    #    except through the aorta: one ring left, the aortic outlet, 16 mm away
    b = read_mesh(out / "lv_ar_connected.vtp")
    assert failures(b, surface_ok) == []
    assert (b.tags == 3).sum() == n_lv + n_ar and (b.tags == 1).sum() == lv.n_cells + ar.n_cells
    (outlet,) = extract_rings(b)
    assert outlet.n_points == n_ar and outlet.centroid[0] < -19
    assert np.linalg.norm(outlet.centroid - np.array([-7, 0, 5]) - 15 * np.array([-0.9063, 0, 0.4226])) < 1e-3

    # d) the mitral orifice: the band is cut exactly on the sphere (signed distance 0)
    #    and the part inside removed; LV (1) and AR (4) untouched
    sph = read_mesh(out / "mitral_sphere.vtp")
    d = read_mesh(out / "lv_ar_reopened.vtp")
    assert failures(d, surface_ok) == [] and set(map(int, np.unique(d.tags))) == {1, 3, 4}
    a_d = _areas(d)
    assert a_d[1] == pytest.approx(_areas(lv)[1], rel=1e-9) and a_d[4] == pytest.approx(_areas(ar)[1], rel=1e-9)
    rings = extract_rings(d)
    assert len(rings) == 2
    mitral = min(rings, key=lambda x: np.linalg.norm(x.centroid - np.array([-7, 0, -4.3])))
    edge = np.median(np.linalg.norm(np.diff(d.points[d.triangles[:, :2]], axis=1), axis=2))
    dist, _, _ = point_surface_distance(mitral.points, sph.points, sph.triangles, signed=True)
    # the cut is exact for the piecewise-linear f, so off the true sphere by at most the
    # interpolation error of a distance of curvature 1/R over an edge: h^2 / (8 R)
    assert np.abs(dist).max() < edge ** 2 / (8 * 3.6)
    assert np.abs(np.linalg.norm(mitral.points - [-7, 0, -4.3], axis=1) - 3.6).max() < 0.1
    # the orifice is (nearly) the flat disc where the band crosses the sphere's centre
    assert mitral.perimeter ** 2 / (4 * np.pi) == pytest.approx(np.pi * 3.6 ** 2, rel=0.05)
    # e) + f) the closed left-heart surface: LV, LA, AR and the two bands, outlet cap
    s = read_mesh(out / "left_heart.vtp")
    assert failures(s, ["closed", "outward"] + surface_ok) == []
    a = _areas(s)
    assert set(a) == {1, 2, 3, 4, 5, 6}
    # the chambers and the root are carried over exactly (rigid placement keeps areas)
    assert a[1] == pytest.approx(_areas(lv)[1], rel=1e-9)
    assert a[2] == pytest.approx(_areas(la)[2], rel=1e-9)
    assert a[4] == pytest.approx(_areas(ar)[1], rel=1e-9)
    for t, src in ((1, d), (4, d)):
        x, y = s.select_cells(s.tags == t), src.select_cells(src.tags == t)
        assert (x.points == y.points).all() and (x.triangles == y.triangles).all(), t
    # the mitral band joins the orifice and the atrium; the outlet cap is flat, a disc of radius 3
    assert a[6] == pytest.approx(np.pi * 9, rel=0.03)
    cap = np.unique(s.triangles[s.tags == 6])
    assert np.abs((s.points[cap] - outlet.centroid) @ outlet.normal).max() < 1e-6
    assert quality.triangle_quality(s.points, s.triangles).min() > 0.4
    # the fluid mesh: conforming with the surface, every tag, nothing inverted
    m = read_mesh(out / "fluid.vtu")
    assert failures(m, ["no_inverted", "conforming", "tagged"]) == []
    assert set(map(int, m.volume_tags)) == {10} and set(map(int, m.face_tags)) == {1, 2, 3, 4, 5, 6}
    assert m.n_faces == s.n_cells
    fb, bad = topology.tet_boundary_faces(m.cells)
    assert bad.size == 0 and len(fb) == s.n_cells
    key = lambda P, T: {np.sort(P[t].view([("", float)] * 3).reshape(3), axis=0).tobytes() for t in T}  # noqa: E731
    assert key(m.points, fb) == key(s.points, s.triangles)
    vol = topology.tet_volumes(m.points, m.cells)
    assert vol.sum() == pytest.approx(topology.signed_volume(s.points, s.triangles), rel=1e-9)
    assert quality.tet_quality(m.points, m.cells).min() > 0.05


def test_commands_writing_their_own_files_are_steps_too(cli, tmp_path):
    """render and report write PNG/HTML themselves (not meshes): the file is made in the
    work folder and moved into the output folder at the end; both read the in-memory mesh."""
    from cardiomesh_cli.render import color_fraction, tag_colors

    spec = write_spec(tmp_path, f"""
steps:
  - id: wall
    run: repair
    in: {DATA}/biv_wall.vtp
  - id: picture
    run: render
    in: "@wall"
    with: {{view: iso, size: "320,240", no-legend: true}}
    save: wall.png
  - id: qc
    run: report
    in: ["@wall", {DATA}/lv_ellipsoid_wall.vtp]
    with: {{title: Pipeline QC}}
    save: qc.html
""")
    out = tmp_path / "o"
    r = cli("run", spec, "-o", out)
    assert r.code == 0, r.err
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    img = (mpimg.imread(str(out / "wall.png"))[..., :3] * 255).round().astype(np.uint8)
    assert img.shape == (240, 320, 3)
    for t, c in tag_colors([1, 2, 3, 4]).items():
        assert color_fraction(img, c) > 0.003, t
    html = (out / "qc.html").read_text()
    assert "<title>Pipeline QC</title>" in html and html.count("<section>") == 2
    assert sorted(p.name for p in out.iterdir()) == ["qc.html", "qc.html.json", "wall.png", "wall.png.json"]


def test_paper_single_chamber_muscle_mesh(cli, tmp_path):
    """Section 3.1: epi − endo by boolean-connection → thickness → thickening → size
    from thickness → remesh → tetmesh → tethex, every stage validated."""
    from cardiomesh_cli.kernels import quality, topology
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    out = tmp_path / "lv"
    r = cli("run", "lv-muscle", "-o", out)
    assert r.code == 0, r.err
    wall = read_mesh(out / "lv_wall.vtp")
    assert set(map(int, np.unique(wall.tags))) == {1, 2, 3}
    assert failures(wall, ["closed", "manifold", "outward", "no_self_intersections"]) == []
    assert quality.triangle_quality(wall.points, wall.triangles).min() >= 0.3
    # thickening: the thinnest wall is raised to (about) the target, nowhere thinner
    thick = read_mesh(out / "lv_thickened.vtp")
    tau = thick.point_data["thickness"]
    wall_pts = np.unique(thick.triangles[np.isin(thick.tags, [1, 2])])
    assert tau[wall_pts].min() >= 0.98 * 3.5
    assert failures(thick, ["closed", "manifold", "no_self_intersections"]) == []
    # the remeshed surface follows h = 0.4 tau within [0.8, 2] (smoothed)
    surf = read_mesh(out / "lv_surface.vtp")
    assert set(map(int, np.unique(surf.tags))) == {1, 2, 3}
    hhat = surf.point_data["hhat"]
    assert hhat.min() >= 0.8 - 1e-9 and hhat.max() <= 2.0 + 1e-9
    # tetrahedra: conforming, positive, tagged; the boundary is the remeshed surface
    tets = read_mesh(out / "lv_tets.vtu")
    assert failures(tets, ["no_inverted", "conforming", "tagged"]) == []
    assert tets.n_faces == surf.n_cells and set(map(int, tets.volume_tags)) == {8}
    vol = topology.tet_volumes(tets.points, tets.cells).sum()
    assert vol == pytest.approx(topology.signed_volume(surf.points, surf.triangles), rel=1e-9)
    # tet-hex: 4 hexahedra per tetrahedron, 3 quads per triangle, all corners positive
    hexes = read_mesh(out / "lv_hexes.vtu")
    assert hexes.cell_type == "hexahedron"
    assert hexes.n_cells == 4 * tets.n_cells and hexes.n_faces == 3 * tets.n_faces
    assert quality.hex_scaled_jacobian(hexes.points, hexes.cells).min() > 0
    assert set(map(int, hexes.face_tags)) == {1, 2, 3} and set(map(int, hexes.volume_tags)) == {8}
    # the final fibres step (LDRB on the tetrahedra, base = the annulus band 3)
    fib = read_mesh(out / "lv_fibres.vtu")
    assert np.array_equal(fib.cells, tets.cells)
    f = fib.point_data["fiber"]
    assert np.abs(np.linalg.norm(f, axis=1) - 1).max() < 1e-10
    assert np.abs(np.einsum("ij,ij->i", f, fib.point_data["sheet"])).max() < 1e-10
    assert np.allclose(fib.point_data["ldrb_epi"][np.unique(fib.faces[fib.face_tags == 1])], 1)


def test_missing_input_of_a_text_typed_argument_is_caught_before_running(cli, tmp_path):
    """connect boolean declares its surfaces as plain text: a file name is still checked."""
    spec = write_spec(tmp_path, f"""
steps:
  - id: first
    run: repair
    in: {WALL}
  - run: connect boolean
    in: ["@first", {tmp_path}/missing_endo.vtp]
    with: {{clip-distance: 0.5, size: 1.0}}
""")
    r = cli("run", spec, "-o", tmp_path / "o")
    assert r.code == 2 and "file not found" in r.err and "missing_endo.vtp" in r.err
    assert "step 2 (boolean: connect boolean)" in r.err
    assert "merged" not in r.err and "step 1/2" not in r.err  # nothing ran


def test_keep_intermediates_writes_every_step_and_bad_output_folder(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    spec = write_spec(tmp_path, BASIC)
    keep = tmp_path / "steps"
    r = cli("run", spec, "-o", tmp_path / "o", "--keep-intermediates", keep)
    assert r.code == 0, r.err
    assert sorted(p.name for p in keep.iterdir() if p.suffix != ".json") == ["big.vtp", "fixed.vtu", "gmsh.msh"]
    fixed = read_mesh(keep / "fixed.vtu")
    assert fixed.n_points == read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp").n_points  # the repaired intermediate
    assert json.loads((keep / "fixed.vtu.json").read_text())["provenance"]["step"]["id"] == "fixed"
    (tmp_path / "afile").write_text("x")
    r = cli("run", spec, "-o", tmp_path / "afile")
    assert r.code == 2 and "is a file, not a folder" in r.err


def test_killed_run_leaves_no_output_and_its_work_folder_is_cleaned(tmp_path):
    """SIGKILL during a step: no saved output appears (they are written only at the end);
    the next run in the same folder removes the dead run's work folder and completes."""
    import signal

    spec = write_spec(tmp_path, f"""
steps:
  - id: ring
    run: convert
    in: {DATA}/biv_wall.vtp
    ext: .vtp
  - id: slow
    run: tetmesh
    in: "@ring"
    with: {{size: 2.0}}
    save: tets.vtu
""")
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "cardiomesh_cli", "run", str(spec), "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    for line in proc.stderr:  # progress lines, one per finished step
        if line.startswith(b"step 1/2 ring"):
            break  # step 1 done, step 2 (seconds of meshing) running
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    stale = list(out.glob(".cardiomesh-run-*"))
    assert len(stale) == 1 and not (out / "tets.vtu").exists()
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "run", str(spec), "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["tets.vtu", "tets.vtu.json"]


@settings(max_examples=8, deadline=None)
@given(st.lists(st.sampled_from([0.5, 2.0, 3.0, -1.0]), min_size=1, max_size=4))
def test_chained_steps_in_memory_equal_the_composition(tmp_path_factory, factors):
    """Invariant: a chain of convert --scale steps run in memory gives the input scaled
    by the product of the factors (options reach each step, outputs feed the next)."""
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.pipeline import load_pipeline, run_pipeline
    from cardiomesh_cli import console

    tmp = tmp_path_factory.mktemp("chain")
    steps = [f"  - id: s0\n    run: convert\n    in: {WALL}\n    with: {{scale: {factors[0]}}}"]
    for i, f in enumerate(factors[1:], 1):
        steps.append(f"  - id: s{i}\n    run: convert\n    in: \"@s{i - 1}\"\n    with: {{scale: {f}}}")
    spec = write_spec(tmp, "steps:\n" + "\n".join(steps) + "\n")
    console.set_quiet(True)
    try:
        written = run_pipeline(load_pipeline(spec), tmp / "o")
    finally:
        console.set_quiet(False)
    assert [p.name for p in written] == [f"s{len(factors) - 1}.vtu"]
    a, b = read_mesh(WALL), read_mesh(written[0])
    assert np.allclose(b.points, a.points * np.prod(factors), rtol=1e-12, atol=1e-12)
    assert (b.triangles == a.triangles).all() and (b.tags == a.tags).all()


def test_names_entry_names_the_tags_of_every_step(cli, tmp_path):
    """``names:`` gives every step the tag names, as --tag-names gives them to one
    command: tag options take the names, and the saved files carry them."""
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.io.tagnames import get as tag_names

    spec = write_spec(tmp_path, """
name: named
names: {5: BASE, 6: ENDO, 7: EPI, 8: MYOCARDIUM}
steps:
  - id: lv
    run: sample
    in: lv-tets
    save: lv.msh
  - id: endo
    run: extract
    in: "@lv"
    with: {tags: ENDO}
    save: endo.vtp
""")
    out = tmp_path / "o"
    r = cli("run", spec, "-o", out)
    assert r.code == 0, r.err
    msh = (out / "lv.msh").read_text()
    names = msh.split("$PhysicalNames")[1].split("$EndPhysicalNames")[0]
    for n in ("BASE", "ENDO", "EPI", "MYOCARDIUM"):
        assert f'"{n}"' in names
    endo = read_mesh(out / "endo.vtp")
    assert set(np.unique(endo.tags).tolist()) == {6} and tag_names(endo) == {6: "ENDO"}
    assert json.loads((out / "endo.vtp.json").read_text())["tag_names"] == {"6": "ENDO"}
    # the command line's --tag-names win over the file's
    by_number = write_spec(tmp_path, spec.read_text().replace("tags: ENDO", "tags: '6'"), "n.yaml")
    r = cli("--tag-names", "6=ENDOCARDIUM", "run", by_number, "-o", tmp_path / "o2")
    assert r.code == 0, r.err
    assert tag_names(read_mesh(tmp_path / "o2" / "endo.vtp")) == {6: "ENDOCARDIUM"}
    # bad names: exit 2 naming the pipeline file, nothing run
    bad = write_spec(tmp_path, spec.read_text().replace("6: ENDO", "6: BASE"), "bad.yaml")
    r = cli("run", bad, "-o", tmp_path / "o3")
    assert r.code == 2 and r.err.count("error:") == 1 and "bad.yaml" in r.err and "BASE" in r.err
    assert not (tmp_path / "o3").exists()
