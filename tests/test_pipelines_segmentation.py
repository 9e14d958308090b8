"""The paper's four pipelines on segmentation-like input (issue #13): every sample
surface they start from is given as a segmentation of a voxel size would give it
(``cardiomesh sample --staircase VOXEL``: voxel mask, flying edges, Taubin, jagged tag
borders and rings), the pipeline remeshes it first (its ``when: "${staircase}"`` step)
and must then run end to end with validated outputs."""

from __future__ import annotations

import numpy as np
import pytest


def _areas(m):
    s = m.boundary_surface() if hasattr(m, "boundary_surface") else m
    from cardiomesh_cli.kernels.topology import triangle_areas

    a = triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


@pytest.mark.parametrize("name", ["lv-wall", "tube", "shell", "lv-open"])
def test_staircase_sample_is_a_valid_segmentation_like_surface(name):
    """A staircased sample keeps its topology (closed or open, rings, components), its
    tags and nearly its area, is manifold, oriented out of the mask, free of
    self-intersections, and is recognised as a staircase by the remesher."""
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.algorithms.remeshing import STAIRCASE_SIGN_CHANGE_FRACTION, staircase_fraction
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.validate import failures

    clean = generate(name)
    s = generate(name, staircase=1.0)
    checks = ["manifold", "oriented", "no_degenerate", "no_self_intersections"]
    closed = len(topology.boundary_halfedges(clean.triangles)) == 0
    assert failures(s, checks + (["closed", "outward"] if closed else [])) == []
    assert len(topology.boundary_loops(s.triangles)) == len(topology.boundary_loops(clean.triangles))
    n_clean, _ = topology.triangle_components(clean.n_points, clean.triangles)
    n_st, _ = topology.triangle_components(s.n_points, s.triangles)
    assert n_st == n_clean
    assert set(np.unique(s.tags)) == set(np.unique(clean.tags))
    a0, a1 = sum(_areas(clean).values()), sum(_areas(s).values())
    # the staircase adds area (steps) and an open ring loses a rim of about a voxel
    assert 0.85 * a0 < a1 < 1.35 * a0
    assert staircase_fraction(s.points, s.triangles) > STAIRCASE_SIGN_CHANGE_FRACTION
    assert staircase_fraction(clean.points, clean.triangles) < STAIRCASE_SIGN_CHANGE_FRACTION
    # deterministic
    again = generate(name, staircase=1.0)
    assert np.array_equal(again.points, s.points) and np.array_equal(again.triangles, s.triangles)


def test_staircase_shell_faces_out_of_the_wall():
    """Two nested components: the inner sphere faces its centre (out of the wall)."""
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.samples import generate

    s = generate("shell", staircase=1.0)
    n, lab = topology.triangle_components(s.n_points, s.triangles)
    vols = topology.component_signed_volumes(s.points, s.triangles, lab, n)
    assert n == 2 and (vols > 0).sum() == 1 and (vols < 0).sum() == 1
    assert abs(vols.sum()) == pytest.approx(4 / 3 * np.pi * (12 ** 3 - 10 ** 3), rel=0.08)


def test_staircase_refuses_volume_samples_and_bad_voxels(cli, tmp_path):
    for argv in (["lv-tets", "--staircase", "1"], ["lv-wall", "--staircase", "0.01"],
                 ["lv-wall", "--staircase", "-1"], ["lv-wall", "--staircase", "1", "--staircase-smoothing", "-2"]):
        r = cli("sample", *argv, "-o", tmp_path / "x.vtp")
        assert r.code == 2 and r.err.count("error:") == 1, (argv, r.err)
    assert not (tmp_path / "x.vtp").exists()


# each pipeline at a voxel size where it failed before issue #13's ring regularisation
# (lv-muscle and biventricular at 1.0 mm, where they have always run):
# * left-heart 0.7 mm: the band between the staircased LV orifice and aortic root folded
#   over itself (94 crossing pairs) — connect surfaces now trims a jagged ring along the
#   smooth curve inside it;
# * two-chambers 1.0 mm: the LV base x = -6 falls on voxel centres, the half-filled voxel
#   layer made the annulus bumpy and its rings wander, the mesh-connection walls crossed
#   it — the pipeline now re-cuts each base by its valve plane and rebuilds the annulus
#   as a band between the two planar rings (and concentric rings keep their labels, so
#   the walls 18/19 stay outer/inner).
# lv-muscle at 1.3 and 1.5 mm stopped in thicken (the narrow base band at the wedge-shaped
# rim folded: the thickened wall crossed itself); thicken now smooths the warp's directions there.
PIPELINES = [("lv-muscle", 1.0), ("lv-muscle", 1.5), ("biventricular", 1.0), ("left-heart", 0.7), ("two-chambers", 1.0)]


@pytest.mark.parametrize("name,voxel", PIPELINES, ids=[f"{p}-{v:g}" for p, v in PIPELINES])
def test_paper_pipeline_runs_on_segmentation_like_input(cli, tmp_path, name, voxel):
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    out = tmp_path / name
    r = cli("run", name, "--set", f"staircase={voxel}", "-o", out)
    assert r.code == 0, r.err
    surface_ok = ["closed", "manifold", "oriented", "no_self_intersections"]
    volume_ok = ["no_inverted", "conforming", "tagged"]
    if name == "lv-muscle":
        wall = read_mesh(out / "lv_wall.vtp")
        assert set(map(int, np.unique(wall.tags))) == {1, 2, 3} and failures(wall, surface_ok) == []
        thick = read_mesh(out / "lv_thickened.vtp")
        wall_pts = np.unique(thick.triangles[np.isin(thick.tags, [1, 2])])
        assert thick.point_data["thickness"][wall_pts].min() >= 0.98 * 3.5
        tets = read_mesh(out / "lv_tets.vtu")
        surf = read_mesh(out / "lv_surface.vtp")
        assert failures(tets, volume_ok) == [] and set(map(int, tets.face_tags)) == {1, 2, 3}
        assert topology.tet_volumes(tets.points, tets.cells).sum() == pytest.approx(
            topology.signed_volume(surf.points, surf.triangles), rel=1e-9)
        from cardiomesh_cli.kernels.quality import hex_scaled_jacobian

        hexes = read_mesh(out / "lv_hexes.vtu")
        assert hexes.n_cells == 4 * tets.n_cells and hex_scaled_jacobian(hexes.points, hexes.cells).min() > 0
    elif name == "biventricular":
        tets = read_mesh(out / "biv_tets.vtu")
        assert failures(tets, volume_ok) == [] and set(_areas(tets)) == {1, 11, 12, 21, 22}
        # the staircased wall encloses the clean wall's volume within a percent
        assert topology.tet_volumes(tets.points, tets.cells).sum() == pytest.approx(59712, rel=0.02)
        assert failures(read_mesh(out / "biv_surface.vtp"), surface_ok) == []
    elif name == "left-heart":
        s = read_mesh(out / "left_heart.vtp")
        assert failures(s, surface_ok + ["outward"]) == [] and set(_areas(s)) == {1, 2, 3, 4, 5, 6}
        m = read_mesh(out / "fluid.vtu")
        assert failures(m, volume_ok) == [] and m.n_faces == s.n_cells
        assert topology.tet_volumes(m.points, m.cells).sum() == pytest.approx(
            topology.signed_volume(s.points, s.triangles), rel=1e-9)
    else:
        m = read_mesh(out / "two_chambers.vtu")
        assert failures(m, volume_ok) == [] and sorted(map(int, np.unique(m.volume_tags))) == [8, 9, 10]
        assert set(_areas(m)) >= {6, 7, 16, 17, 18, 19}
        fluid = read_mesh(out / "fluid.vtu")
        assert failures(fluid, volume_ok) == [] and set(map(int, fluid.face_tags)) == {6, 16, 19}
        cav = read_mesh(out / "cavity.vtp")
        assert topology.tet_volumes(fluid.points, fluid.cells).sum() == pytest.approx(
            abs(topology.signed_volume(cav.points, cav.triangles)), rel=1e-9)


def test_when_false_step_stands_for_its_input(cli, tmp_path):
    """A step whose 'when' is 0 is skipped; later references to it get its input."""
    from cardiomesh_cli.io import read_mesh

    spec = tmp_path / "p.yaml"
    spec.write_text("""
vars: {smooth: 0}
steps:
  - id: raw
    run: sample
    in: lv-wall
  - id: wall
    run: remesh
    when: "${smooth}"
    in: "@raw"
    with: {size: 3}
  - id: tagged
    run: tag constant
    in: "@wall"
    with: {inside-tag: 9}
    save: out.vtp
""")
    r = cli("run", spec, "-o", tmp_path / "a")
    assert r.code == 0, r.err
    # the progress counts the steps that run: 2 of them, the last one the file's third
    assert "step 2/2 tagged (tag constant)" in r.err and "/3" not in r.err, r.err
    from cardiomesh_cli.samples import generate

    raw = generate("lv-wall")
    a = read_mesh(tmp_path / "a" / "out.vtp")
    assert a.n_cells == raw.n_cells and set(map(int, a.tags)) == {9}
    r = cli("run", spec, "--set", "smooth=1", "-o", tmp_path / "b")
    assert r.code == 0, r.err
    assert read_mesh(tmp_path / "b" / "out.vtp").n_cells != raw.n_cells
    # a conditional step must name its input step and may not save
    bad = spec.read_text().replace('    in: "@raw"\n    with: {size: 3}', '    in: lv-wall\n    with: {size: 3}')
    spec.write_text(bad)
    r = cli("run", spec, "-o", tmp_path / "c")
    assert r.code == 2 and r.err.count("error:") == 1 and "when" in r.err


def test_a_step_no_saved_output_needs_does_not_run(cli, tmp_path):
    """A step whose output no later step reads and none saves is left out (and said):
    e.g. the sample step of a pipeline given its input as a file.  Here it would fail."""
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.io import write_mesh

    src = tmp_path / "wall.vtp"
    write_mesh(generate("lv-wall"), src)
    spec = tmp_path / "p.yaml"
    spec.write_text(f"""
vars: {{input: "@raw"}}
steps:
  - id: raw
    run: remesh
    in: {src}
    with: {{size: -1}}
  - id: tagged
    run: tag constant
    in: ${{input}}
    save: out.vtp
""")
    r = cli("run", spec, "-o", tmp_path / "a")
    assert r.code == 2  # the step runs (and fails on its size) when its output is the input
    r = cli("run", spec, "--set", f"input={src}", "-o", tmp_path / "b")
    assert r.code == 0, r.err
    assert "not run, no saved output needs them: raw" in r.err and "step 1/1 tagged" in r.err
    assert (tmp_path / "b" / "out.vtp").is_file()
