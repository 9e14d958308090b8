"""repair on the defects segmentations deliver (tests/seglike.py): each defect class
becomes a mesh `check` accepts, with its tags and their areas kept and the fix
reported with a count; what cannot be fixed is named."""

from __future__ import annotations

import numpy as np
import pytest

import seglike
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.algorithms.repair import repair_surface
from cardiomesh_cli.validate import DEFAULT_CHECK, failures


def tag_areas(s):
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


@pytest.fixture(scope="module")
def clean():
    return seglike.capped_cavity()


EXPECT = {  # defect -> (report kind, count, area tolerance)
    "flipped_cap": ("reoriented_triangles", None, 1e-9),
    "fin": ("fins", 1, 1e-9),
    "coincident_vertices": ("coincident_vertices", None, 1e-9),
    "islands": ("islands", 3, 1e-9),
    "fold": ("self_intersections", None, 0.01),
}


@pytest.mark.parametrize("defect", sorted(EXPECT))
def test_repair_turns_each_defect_into_a_valid_mesh(clean, defect):
    bad = seglike.DEFECTS[defect]()
    assert failures(bad, list(DEFAULT_CHECK) + ["closed"]) or defect == "islands"
    fixed, report = repair_surface(bad)
    assert failures(fixed, list(DEFAULT_CHECK) + ["closed"]) == []
    kind, count, tol = EXPECT[defect]
    assert kind in report.counts and report.counts[kind] > 0
    if count is not None:
        assert report.counts[kind] == count
    assert not report.unfixed
    before, after = tag_areas(clean), tag_areas(fixed)
    assert set(after) == set(before)
    for t in before:
        assert abs(after[t] / before[t] - 1) <= tol, (t, before[t], after[t])
    assert topology.signed_volume(fixed.points, fixed.triangles) > 0


def test_counts_of_simple_defects(clean):
    cap = int((clean.tags == seglike.CAP).sum())
    _, r = repair_surface(seglike.flipped_cap())
    assert r.counts["reoriented_triangles"] == cap  # the smaller piece is flipped, not the wall
    border = len(np.intersect1d(clean.triangles[clean.tags == seglike.CAP].ravel(),
                                clean.triangles[clean.tags == seglike.WALL].ravel()))
    _, r = repair_surface(seglike.with_coincident_vertices())
    assert r.counts["coincident_vertices"] == border


def test_islands_are_kept_below_a_zero_threshold():
    bad = seglike.with_islands()
    fixed, r = repair_surface(bad, min_island_area=0.0)
    assert "islands" not in r.counts
    assert topology.triangle_components(fixed.n_points, fixed.triangles)[0] == 4


def test_fold_is_filled_with_the_tag_of_its_surroundings(clean):
    fixed, r = repair_surface(seglike.with_fold())
    assert set(np.unique(fixed.tags)) == {seglike.WALL, seglike.CAP}
    assert int((fixed.tags == seglike.CAP).sum()) == int((clean.tags == seglike.CAP).sum())
    assert abs(topology.signed_volume(fixed.points, fixed.triangles)
               / topology.signed_volume(clean.points, clean.triangles) - 1) < 0.01


def test_touching_chambers_are_separated():
    from cardiomesh_cli.algorithms.repair import manifold_patches

    bad = seglike.touching_chambers()
    # one piece by vertices, two by edges: the chambers share a (non-manifold) vertex
    assert topology.triangle_components(bad.n_points, bad.triangles)[0] == 1
    assert manifold_patches(bad.triangles)[0] == 2
    fixed, r = repair_surface(bad)
    assert failures(fixed, list(DEFAULT_CHECK) + ["closed"]) == []
    assert r.counts["split_vertices"] >= 1
    n, lab = topology.triangle_components(fixed.n_points, fixed.triangles)
    assert n == 2
    vols = topology.component_signed_volumes(fixed.points, fixed.triangles, lab, n)
    assert np.allclose(vols, vols[0], rtol=1e-6) and (vols > 0).all()


def test_a_large_self_intersection_is_named_not_fixed(clean):
    bad = clean.copy()
    # push a whole side of the wall through the opposite side
    side = bad.points[:, 0] > 0.3 * bad.points[:, 0].max()
    bad.points[side, 0] -= 1.6 * bad.points[:, 0].max()
    assert failures(bad, ["no_self_intersections"])
    fixed, r = repair_surface(bad)
    assert r.unfixed and "too large" in r.unfixed[0]


def test_cli_repair_reports_and_check_accepts(tmp_path, cli):
    from cardiomesh_cli.io import write_mesh

    src, out = tmp_path / "fin.vtp", tmp_path / "fixed.vtp"
    write_mesh(seglike.with_fin(), src)
    r = cli("repair", src, "-o", out)
    assert r.code == 0, r.err
    assert "removed 1 fin(s)" in r.err
    assert cli("check", out, "--require", "closed").code == 0
    bad = seglike.capped_cavity()
    side = bad.points[:, 0] > 0.3 * bad.points[:, 0].max()
    bad.points[side, 0] -= 1.6 * bad.points[:, 0].max()
    write_mesh(bad, src)
    r = cli("repair", src, "-o", out, "--force")
    assert r.code == 2
    errs = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert len(errs) == 1 and "fin.vtp" in errs[0] and "self-intersection" in errs[0]
    assert cli("repair", src, "-o", out, "--min-island-area", "-1").code == 2


def test_touching_labels_of_a_label_map_are_separated_by_tag(tmp_path, cli):
    """seg-heart: one flying-edges surface per label, touching labels share their faces
    (edges used four times).  repair keeps one copy of each shared face per label, gives
    each label its own vertices (moved into the label) and accepts the result: five
    closed, manifold labels, outward by nesting, no crossings; every label keeps its
    triangles and, within half a percent, its area.  Seconds, not a refusal after 100 s."""
    import time

    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.algorithms.repair import label_interface_triangles
    from cardiomesh_cli.samples import generate

    bad = generate("seg-heart")
    shared = label_interface_triangles(bad)
    assert len(shared) > 0 and (topology.edge_info(bad.triangles).counts > 2).any()
    t0 = time.perf_counter()
    fixed, r = repair_surface(bad)
    assert time.perf_counter() - t0 < 60
    assert r.counts["label_interfaces"] == len(shared) and not r.unfixed
    assert failures(fixed, list(DEFAULT_CHECK) + ["closed", "outward", "no_duplicate_cells"]) == []
    assert "duplicate_triangles" not in r.counts   # the shared faces are kept, once per label
    before, after = tag_areas(bad), tag_areas(fixed)
    assert set(after) == set(before) == {1, 2, 3, 4, 5}
    for t in before:
        assert (fixed.tags == t).sum() == (bad.tags == t).sum()
        assert after[t] == pytest.approx(before[t], rel=5e-3), t
        sub = fixed.select_cells(fixed.tags == t)
        assert failures(sub, ["closed", "manifold", "oriented"]) == [], t
    # the command line: the same, in seconds
    from cardiomesh_cli.io import write_mesh

    src, out = tmp_path / "heart.vtp", tmp_path / "heart_fixed.vtp"
    write_mesh(bad, src)
    res = cli("repair", src, "-o", out)
    assert res.code == 0, res.err
    assert "touching labels" in res.err and cli("check", out).code == 0
    assert read_mesh(out).n_cells == bad.n_cells
