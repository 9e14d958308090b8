"""repair on the defects segmentations deliver (the package samples seg-lv-defects and
seg-lv-nonmanifold, and two variants built here from seg-lv-cavity: an open fin and two
touching chambers): each defect class becomes a mesh `check` accepts, with its tags and
their areas kept and the fix reported with a count; what cannot be fixed is named."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.kernels import topology
from cardiomesh_cli.algorithms.repair import repair_surface
from cardiomesh_cli.samples import generate
from cardiomesh_cli.samples.segmentation import (AORTIC_CAP, CAVITY_WALL, COINCIDENT, DEGENERATE, FLIPPED_CAP, FOLD,
                                                 ISLANDS, MITRAL_CAP)
from cardiomesh_cli.validate import DEFAULT_CHECK, degenerate_triangles, failures

#: a 1.5 mm voxel keeps the samples small (about 6,300 triangles)
VOXEL = 1.5
N_ISLANDS = 3
N_FINS = 2


def tag_areas(s):
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


@pytest.fixture(scope="module")
def clean():
    """The cavity the defective samples are made from (same voxel, same smoothing)."""
    return generate("seg-lv-cavity", voxel=VOXEL)


def open_fin(s):
    """A two-triangle flap standing on one wall edge: a non-manifold edge (3 triangles)
    and free edges (the samples' fins are closed wedges)."""
    s = s.copy()
    wall = np.flatnonzero(s.tags == CAVITY_WALL)
    t = int(wall[len(wall) // 3])
    a, b = s.triangles[t, 0], s.triangles[t, 1]
    n = topology.triangle_normals(s.points, s.triangles[[t]])[0]
    mid = 0.5 * (s.points[a] + s.points[b])
    tip1, tip2 = mid + 2.0 * n, mid + 2.0 * n + (s.points[b] - s.points[a])
    k = s.n_points
    s.points = np.vstack([s.points, tip1, tip2])
    s.triangles = np.vstack([s.triangles, [[a, b, k], [b, k + 1, k]]])
    s.tags = np.concatenate([s.tags, [CAVITY_WALL, CAVITY_WALL]]).astype(np.int32)
    return s


DEFECTS = {  # defect -> (sample, parameters)
    "flipped_cap": ("seg-lv-defects", dict(defects=FLIPPED_CAP)),
    "coincident_vertices": ("seg-lv-defects", dict(defects=COINCIDENT)),
    "islands": ("seg-lv-defects", dict(defects=ISLANDS, islands=N_ISLANDS)),
    "fold": ("seg-lv-defects", dict(defects=FOLD)),
    "degenerate": ("seg-lv-defects", dict(defects=DEGENERATE)),
    "closed_fins": ("seg-lv-nonmanifold", dict(fins=N_FINS)),
    "open_fin": (None, {}),
}


def defective(defect, clean):
    name, params = DEFECTS[defect]
    return open_fin(clean) if name is None else generate(name, voxel=VOXEL, **params)


EXPECT = {  # defect -> (report kind, count (None: checked below), area tolerance)
    "flipped_cap": ("reoriented_triangles", None, 1e-9),
    "coincident_vertices": ("coincident_vertices", None, 1e-9),
    "islands": ("islands", N_ISLANDS, 1e-9),
    "fold": ("self_intersections", None, 0.01),
    "degenerate": ("degenerate_triangles", None, 1e-9),
    # a closed wedge is split off its wall edge (2 vertices each, moved by 1e-3 of an
    # edge towards their patches) and removed as an island
    "closed_fins": ("islands", N_FINS, 1e-6),
    "open_fin": ("fins", 1, 1e-9),
}


@pytest.mark.parametrize("defect", sorted(EXPECT))
def test_repair_turns_each_defect_into_a_valid_mesh(clean, defect):
    bad = defective(defect, clean)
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
    cap = int((clean.tags == MITRAL_CAP).sum())
    _, r = repair_surface(defective("flipped_cap", clean))
    assert r.counts["reoriented_triangles"] == cap  # the smaller piece is flipped, not the wall
    border = len(np.intersect1d(clean.triangles[clean.tags == AORTIC_CAP].ravel(),
                                clean.triangles[clean.tags != AORTIC_CAP].ravel()))
    _, r = repair_surface(defective("coincident_vertices", clean))
    assert r.counts["coincident_vertices"] == border
    bad = defective("degenerate", clean)
    zero = len(degenerate_triangles(bad.points, bad.triangles))   # what check counts
    _, r = repair_surface(bad)
    assert zero > 0 and r.counts["degenerate_triangles"] == zero
    _, r = repair_surface(defective("closed_fins", clean))
    assert r.counts["split_vertices"] == 2 * N_FINS   # the two ends of each fin's wall edge


def test_islands_are_kept_below_a_zero_threshold(clean):
    bad = defective("islands", clean)
    fixed, r = repair_surface(bad, min_island_area=0.0)
    assert "islands" not in r.counts
    assert topology.triangle_components(fixed.n_points, fixed.triangles)[0] == 1 + N_ISLANDS


def test_fold_is_filled_with_the_tag_of_its_surroundings(clean):
    fixed, r = repair_surface(defective("fold", clean))
    assert set(np.unique(fixed.tags)) == {CAVITY_WALL, MITRAL_CAP, AORTIC_CAP}
    for cap in (MITRAL_CAP, AORTIC_CAP):
        assert int((fixed.tags == cap).sum()) == int((clean.tags == cap).sum())
    assert abs(topology.signed_volume(fixed.points, fixed.triangles)
               / topology.signed_volume(clean.points, clean.triangles) - 1) < 0.01


def touching_chambers():
    """Two small cavities (the second the mirror image of the first) touching at one
    vertex shared by both: a non-manifold vertex, as when two chambers' masks touch."""
    s = generate("seg-lv-cavity", semi_axis_x=12.0, semi_axis_y=10.0, semi_axis_z=18.0)
    v = int(np.argmax(s.points[:, 0]))
    mirror = s.points.copy()
    mirror[:, 0] = 2.0 * s.points[v, 0] - mirror[:, 0]
    n = s.n_points
    ids = np.arange(n) + n
    ids[v] = v  # the touching vertex is shared
    tris2 = ids[s.triangles][:, [0, 2, 1]]  # a mirror image: reverse the winding to stay outward
    s.points = np.vstack([s.points, mirror])
    s.triangles = np.vstack([s.triangles, tris2])
    s.tags = np.concatenate([s.tags, s.tags + 100]).astype(np.int32)  # second chamber: tags 101, 110, 111
    return s


def test_touching_chambers_are_separated():
    from cardiomesh_cli.algorithms.repair import manifold_patches

    bad = touching_chambers()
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
    assert set(np.unique(fixed.tags)) == set(np.unique(bad.tags))


def test_a_large_self_intersection_is_named_not_fixed(clean):
    bad = clean.copy()
    # push a whole side of the wall through the opposite side
    side = bad.points[:, 0] > 0.3 * bad.points[:, 0].max()
    bad.points[side, 0] -= 1.6 * bad.points[:, 0].max()
    assert failures(bad, ["no_self_intersections"])
    fixed, r = repair_surface(bad)
    assert r.unfixed and "too large" in r.unfixed[0]


def test_overlapping_closed_chambers_are_named_with_what_resolves_them(clean):
    """Two closed chambers that overlap (a whole-heart template's): no local repair undoes
    that, and the refusal says that the crossings are between pieces and that tetmesh
    resolves them; a fold within one piece (the test above) gets no such hint."""
    other = clean.copy()
    other.points = other.points + np.array([0.45 * np.ptp(clean.points[:, 0]), 0.0, 0.0])
    two = clean.copy()
    two.points = np.vstack([clean.points, other.points])
    two.triangles = np.vstack([clean.triangles, other.triangles + clean.n_points])
    two.tags = np.concatenate([clean.tags, clean.tags + 100]).astype(np.int32)
    assert topology.triangle_components(two.n_points, two.triangles)[0] == 2
    fixed, r = repair_surface(two)
    assert r.unfixed and "too large" in r.unfixed[0]
    assert "between 2 different connected pieces that overlap" in r.unfixed[0]
    assert "tetmesh" in r.unfixed[0]
    bad = clean.copy()
    side = bad.points[:, 0] > 0.3 * bad.points[:, 0].max()
    bad.points[side, 0] -= 1.6 * bad.points[:, 0].max()
    _, r1 = repair_surface(bad)
    assert r1.unfixed and "connected pieces" not in r1.unfixed[0]


def test_cli_repair_reports_and_check_accepts(tmp_path, cli):
    from cardiomesh_cli.io import write_mesh

    src, out = tmp_path / "fin.vtp", tmp_path / "fixed.vtp"
    write_mesh(open_fin(generate("seg-lv-cavity", voxel=VOXEL)), src)
    r = cli("repair", src, "-o", out)
    assert r.code == 0, r.err
    assert "removed 1 fin(s)" in r.err
    assert cli("check", out, "--require", "closed").code == 0
    bad = generate("seg-lv-cavity", voxel=VOXEL)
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
