"""Segmentation-like samples (cardiomesh_cli.samples.segmentation): the voxel
staircase, planar valve caps with jagged borders, the touching chambers of the
label-mask heart, and the defects each sample claims — really there, named by
``cardiomesh check``, and nothing else wrong."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from cardiomesh_cli import samples
from cardiomesh_cli.kernels import topology
from cardiomesh_cli.errors import InputError
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.samples import segmentation as seg
from cardiomesh_cli.validate import (ALL_REQUIREMENTS, coincident_vertex_groups, failures, failures_each,
                                     self_intersections)

#: every surface requirement a check can name
CHECKS = [r for r in ALL_REQUIREMENTS if r not in ("no_inverted", "conforming", "tagged")]
SEMI = np.array([18.0, 16.0, 28.0])   # seg-lv-cavity's default semi-axes (mm)
SEG_NAMES = ["seg-lv-cavity", "seg-heart", "seg-lv-defects", "seg-lv-nonmanifold"]


@functools.lru_cache(maxsize=None)
def default(name, **params):
    return samples.generate(name, **params)


def failing(s):
    return {r for r, probs in failures_each(s, CHECKS).items() if probs}


def cap_of_unit_sphere(c):
    """Volume of the cap u·q > c of the unit ball."""
    return np.pi * (1 - c) ** 2 * (2 + c) / 3


def section_area(direction, c, semi):
    """Area of the ellipsoid's plane section that is the image of the unit disc u·q = c."""
    return np.pi * (1 - c ** 2) * semi.prod() * np.linalg.norm(direction / semi)


def wall_area(semi, n=400_000):
    """Area of the ellipsoid outside the two valve caps (quadrature on a Fibonacci
    point set of the unit sphere: dA = abc |q / semi| dS)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5 ** 0.5) * i
    q = np.c_[np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z]
    keep = np.all([q @ u <= c for u, c in (seg._MITRAL, seg._AORTIC)], axis=0)
    return 4 * np.pi / n * float((semi.prod() * np.linalg.norm(q / semi, axis=1))[keep].sum())


def axis_aligned_fraction(normals, weights, degrees=5.0):
    return float(weights[np.abs(normals).max(1) > np.cos(np.radians(degrees))].sum() / weights.sum())


def test_registry_entries():
    for name in SEG_NAMES:
        smp = samples.SAMPLES[name]
        assert smp.group == "segmentation" and smp.kind == "surface"
        for k in smp.parameters():     # every parameter explained, with its unit
            assert k in samples.PARAMETER_HELP and "(" in samples.PARAMETER_HELP[k]
    assert samples.SAMPLES["seg-lv-cavity"].defects == ()
    assert set(samples.SAMPLES["seg-heart"].tags) == {1, 2, 3, 4, 5}
    assert samples.SAMPLES["seg-heart"].tags[3] == "LV" and samples.SAMPLES["seg-heart"].tags[1] == "LV myocardium"


@pytest.mark.parametrize("name", SEG_NAMES)
def test_declared_defects_are_exactly_what_fails(name):
    s = default(name)
    assert failing(s) - {"closed"} == set(samples.SAMPLES[name].defects) - {"closed"}
    assert ("closed" in failing(s)) == (not samples.SAMPLES[name].closed)


# ------------------------------------------------------------------ seg-lv-cavity

def test_cavity_is_clean_closed_and_outward():
    s = default("seg-lv-cavity")
    assert failures(s, CHECKS) == []
    assert set(np.unique(s.tags).tolist()) == {1, 10, 11}
    assert topology.triangle_components(s.n_points, s.triangles)[0] == 1
    assert topology.signed_volume(s.points, s.triangles) > 0


def test_cavity_volume_and_cap_areas_match_the_mask():
    s = default("seg-lv-cavity")
    a = topology.triangle_areas(s.points, s.triangles)
    cut = sum(cap_of_unit_sphere(c) for _, c in (seg._MITRAL, seg._AORTIC)) * SEMI.prod()
    expected = 4 / 3 * np.pi * SEMI.prod() - cut
    assert topology.signed_volume(s.points, s.triangles) == pytest.approx(expected, rel=0.01)
    for (u, c), tag in ((seg._MITRAL, 10), (seg._AORTIC, 11)):
        assert a[s.tags == tag].sum() == pytest.approx(section_area(u, c, SEMI), rel=0.03)
    # the wall: a staircase has more area than the smooth ellipsoid; smoothing removes most of the excess
    wall = wall_area(SEMI)
    assert 1.0 < a[s.tags == 1].sum() / wall < 1.04
    raw = default("seg-lv-cavity", smoothing=0)
    assert 1.05 < topology.triangle_areas(raw.points, raw.triangles)[raw.tags == 1].sum() / wall < 1.15


def test_caps_are_planar_with_jagged_borders_and_a_sharp_crease():
    s = default("seg-lv-cavity")
    fn = topology.triangle_normals(s.points, s.triangles)
    for (u, c), tag in ((seg._MITRAL, 10), (seg._AORTIC, 11)):
        n, d = seg._plane(u, c, SEMI)
        cap = s.tags == tag
        pts = s.points[np.unique(s.triangles[cap])]
        assert np.abs(pts @ n - d).max() < 1e-9                  # planar
        assert np.allclose(fn[cap], n, atol=1e-9)                 # wound outward, along the plane normal
        assert cap.sum() < 400                                    # boundary points only, as a hole filler makes
        (ring,) = extract_rings(s, cap)
        p = ring.points
        assert set(ring.vertices.tolist()) == set(np.unique(s.triangles[cap]).tolist())
        # jagged: the border turns several times more than a convex curve (2π) ...
        e0, e1 = p - np.roll(p, 1, 0), np.roll(p, -1, 0) - p
        cosang = np.einsum("ij,ij->i", e0, e1) / np.linalg.norm(e0, axis=1) / np.linalg.norm(e1, axis=1)
        assert np.arccos(np.clip(cosang, -1, 1)).sum() > 2 * 2 * np.pi
        # ... and leaves the smooth section of the ellipsoid by a fraction of a voxel
        off = np.abs(np.linalg.norm(p / SEMI, axis=1) - 1) * SEMI.min()
        assert 0.1 < off.max() < 1.5
        # the crease: wall triangles along the border make a sharp angle with the cap
        wall_at_border = (s.tags == 1) & np.isin(s.triangles, ring.vertices).sum(1).astype(bool)
        angle = np.degrees(np.arccos(np.clip(fn[wall_at_border] @ n, -1, 1)))
        assert np.median(angle) > 30


def test_staircase_partly_remains():
    def fraction(s):
        wall = s.tags == 1
        return axis_aligned_fraction(topology.triangle_normals(s.points, s.triangles)[wall],
                                     topology.triangle_areas(s.points, s.triangles)[wall])

    s = default("seg-lv-cavity")
    wall = s.tags == 1
    centroids = s.points[s.triangles[wall]].mean(1)
    smooth = axis_aligned_fraction(centroids / SEMI ** 2 / np.linalg.norm(centroids / SEMI ** 2, axis=1)[:, None],
                                   topology.triangle_areas(s.points, s.triangles)[wall])
    assert fraction(s) > 3 * smooth                      # terraces: normals along the voxel axes
    raw, smoothed = default("seg-lv-cavity", smoothing=0), default("seg-lv-cavity", smoothing=40)
    assert fraction(raw) > fraction(s) > fraction(smoothed)
    # raw flying edges: vertices on grid-edge midpoints, so one coordinate per vertex is a voxel centre
    frac = np.abs(raw.points[np.unique(raw.triangles[raw.tags == 1])] - np.rint(raw.points[np.unique(
        raw.triangles[raw.tags == 1])])) < 1e-9
    assert frac.sum(1).mean() > 1.5


@pytest.mark.parametrize("params", [{"voxel": 2.0}, {"voxel": 0.7, "smoothing": 0}, {"semi_axis_x": 22.0}])
def test_cavity_parameters(params):
    s = samples.generate("seg-lv-cavity", **params)
    base = default("seg-lv-cavity")
    assert failures(s, CHECKS) == []
    voxel = params.get("voxel", 1.0)
    assert s.n_cells == pytest.approx(base.n_cells / voxel ** 2, rel=0.2)
    semi = np.array([params.get("semi_axis_x", 18.0), 16.0, 28.0])
    cut = sum(cap_of_unit_sphere(c) for _, c in (seg._MITRAL, seg._AORTIC)) * semi.prod()
    assert topology.signed_volume(s.points, s.triangles) == pytest.approx(4 / 3 * np.pi * semi.prod() - cut,
                                                                         rel=0.015 * voxel)


# ------------------------------------------------------------------ seg-heart

def test_heart_labels_are_closed_surfaces_that_touch():
    s = default("seg-heart")
    assert set(np.unique(s.tags).tolist()) == {1, 2, 3, 4, 5}
    for tag in range(1, 6):
        part = s.select_cells(s.tags == tag)
        assert failures(part, CHECKS) == [], tag
        assert topology.triangle_components(part.n_points, part.triangles)[0] == 1
    assert failing(s) == {"manifold", "no_duplicate_cells"}
    # the touching: every duplicate triangle is one of two labels, wound opposite
    key = np.sort(s.triangles, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    assert counts.max() == 2
    order = np.argsort(inv, kind="stable")
    same = np.flatnonzero(inv[order][1:] == inv[order][:-1])
    i, j = order[same], order[same + 1]
    assert np.all(s.tags[i] != s.tags[j])
    ni = topology.triangle_normals(s.points, s.triangles[i])
    nj = topology.triangle_normals(s.points, s.triangles[j])
    assert np.allclose(ni, -nj, atol=1e-9)
    pairs = {tuple(p) for p in np.sort(np.stack([s.tags[i], s.tags[j]], 1), 1).tolist()}
    # LV in myocardium, mitral (LV-LA), septum (myocardium-RV), tricuspid (RV-RA), atrial septum (LA-RA)
    assert {(1, 3), (2, 3), (1, 5), (4, 5), (2, 4)} <= pairs
    # where labels meet, edges have four triangles
    e = topology.edge_info(s.triangles)
    assert set(np.unique(e.counts).tolist()) == {2, 4}


def test_heart_volumes_match_the_shapes():
    s = default("seg-heart")
    vol = {t: topology.signed_volume(s.points, s.triangles[s.tags == t]) for t in range(1, 6)}
    lv = np.array([17.0, 15.0, 30.0])
    myo = np.array([25.0, 23.0, 36.0])     # centre z = -2, cut at the base plane z = 24
    v_lv = 4 / 3 * np.pi * lv.prod()
    v_myo = (4 / 3 * np.pi - cap_of_unit_sphere(26 / 36)) * myo.prod() - (v_lv - cap_of_unit_sphere(24 / 30) * lv.prod())
    assert vol[3] == pytest.approx(v_lv, rel=0.01)
    assert vol[1] == pytest.approx(v_myo, rel=0.02)
    # the other chambers are their ellipsoids less what the later shapes painted over
    for tag, r in ((2, (16, 14, 12)), (4, (14, 14, 13)), (5, (16, 19, 30))):
        assert 0.3 * 4 / 3 * np.pi * np.prod(r) < vol[tag] < 4 / 3 * np.pi * np.prod(r)


# ------------------------------------------------------------------ defects

@pytest.mark.parametrize("bit", list(seg.DEFECT_CHECKS))
def test_each_defect_alone_fails_exactly_its_checks(bit):
    s = samples.generate("seg-lv-defects", defects=bit)
    assert failing(s) == set(seg.DEFECT_CHECKS[bit])
    clean = default("seg-lv-cavity")
    if bit == seg.COINCIDENT:
        # the aortic cap's own copies of its border points: merged, the cavity is clean again
        border = extract_rings(clean, clean.tags == 11)[0].vertices
        assert failures(s, ["no_coincident_vertices"]) == [f"{len(border)} coincident vertices (repair merges them)"]
        lab = coincident_vertex_groups(s.points)
        _, first, inv = np.unique(lab, return_index=True, return_inverse=True)
        merged = type(s)(s.points[first], inv.reshape(-1)[s.triangles], s.tags)
        assert failures(merged, CHECKS) == []
    elif bit == seg.FLIPPED_CAP:
        cap = s.tags == 10
        border = extract_rings(clean, clean.tags == 10)[0].vertices
        assert topology.edge_info(s.triangles).inconsistent.sum() == len(border)
        fixed = s.copy()
        fixed.triangles[cap] = fixed.triangles[cap][:, [0, 2, 1]]
        assert failures(fixed, CHECKS) == []
    elif bit == seg.ISLANDS:
        n, lab = topology.triangle_components(s.n_points, s.triangles)
        assert n == 1 + 6
        areas = np.bincount(lab, weights=topology.triangle_areas(s.points, s.triangles))
        assert np.sort(areas)[:-1].max() < 0.01 * areas.max()
        assert np.all(topology.component_signed_volumes(s.points, s.triangles, lab, n) > 0)  # closed, outward
        main = s.select_cells(lab == np.argmax(areas))
        assert failures(main, CHECKS) == []
    elif bit == seg.FOLD:
        si = self_intersections(s.points, s.triangles)
        assert len(si) >= 3
        moved = np.flatnonzero(np.any(s.points != clean.points, axis=1))
        assert len(moved) == 1
        # every crossing pair has a triangle of the dragged vertex's fan
        fan = np.isin(s.triangles, moved).any(1)
        assert np.all(fan[si].any(1))
    elif bit == seg.DEGENERATE:
        a = topology.triangle_areas(s.points, s.triangles)
        assert (a < 1e-12).sum() == 3
        assert failures(s, ["closed", "manifold", "oriented"]) == []


def test_defects_default_has_them_all_and_check_names_each(tmp_path, capsys):
    from cardiomesh_cli.cli import main

    smp = samples.SAMPLES["seg-lv-defects"]
    assert smp.parameters()["defects"] == seg.ALL_DEFECTS
    out = tmp_path / "defects.vtp"
    assert main(["sample", "seg-lv-defects", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(out), "--require", "no_islands,closed"]) == 2
    err = capsys.readouterr().err
    for message in ("degenerate (zero-area) triangles", "coincident vertices", "inconsistent orientation",
                    "tiny disconnected islands", "self-intersecting", "surface not closed"):
        assert message in err
    assert "non-manifold" not in err and "duplicate" not in err
    assert set(smp.defects) == {"no_degenerate", "no_coincident_vertices", "oriented", "no_islands",
                                "no_self_intersections", "closed"}
    from cardiomesh_cli.io import read_mesh

    assert failing(read_mesh(out)) == set(smp.defects)


def test_nonmanifold_fins(tmp_path, capsys):
    from cardiomesh_cli.cli import main

    s = default("seg-lv-nonmanifold")
    clean = default("seg-lv-cavity")
    e = topology.edge_info(s.triangles)
    assert (e.counts == 4).sum() == 3 and (e.counts > 4).sum() == 0
    assert failing(s) == {"manifold"}
    # the fins stand off the wall: nothing crosses (validate does not test non-manifold input)
    assert len(self_intersections(s.points, s.triangles)) == 0
    # without the fins' triangles it is the clean cavity
    assert np.array_equal(s.points[:clean.n_points], clean.points)
    assert np.array_equal(s.triangles[:clean.n_cells], clean.triangles)
    out = tmp_path / "fins.vtp"
    assert main(["sample", "seg-lv-nonmanifold", "-o", str(out), "-p", "fins=5"]) == 0
    capsys.readouterr()
    assert main(["check", str(out)]) == 2
    assert "5 non-manifold edges" in capsys.readouterr().err


# ------------------------------------------------------------------ CLI, determinism

def test_clean_cavity_passes_check(tmp_path):
    from cardiomesh_cli.cli import main

    out = tmp_path / "cavity.vtp"
    assert main(["sample", "seg-lv-cavity", "-o", str(out)]) == 0
    assert main(["check", str(out), "--require", "closed,tags,no_islands"]) == 0


@pytest.mark.parametrize("name", SEG_NAMES)
def test_same_bytes_twice(name, tmp_path, monkeypatch):
    from cardiomesh_cli.cli import main

    files = []
    for d in ("one", "two"):      # the same argv (the file records it), two folders
        (tmp_path / d).mkdir()
        monkeypatch.chdir(tmp_path / d)
        assert main(["sample", name, "-o", "out.vtp"]) == 0
        files.append((tmp_path / d / "out.vtp").read_bytes())
    assert files[0] == files[1]


@pytest.mark.parametrize("name, params", [
    ("seg-lv-cavity", {"voxel": 0}),
    ("seg-lv-cavity", {"voxel": 0.01}),
    ("seg-lv-cavity", {"smoothing": -1}),
    ("seg-lv-cavity", {"semi_axis_x": 2}),
    ("seg-heart", {"voxel": 10}),
    ("seg-lv-defects", {"defects": 32}),
    ("seg-lv-defects", {"islands": 0}),
    ("seg-lv-nonmanifold", {"fins": 0}),
    ("seg-lv-nonmanifold", {"fin_height": -1}),
])
def test_bad_parameters(name, params):
    with pytest.raises(InputError):
        samples.generate(name, **params)


def test_help_explains_the_parameters(capsys):
    from cardiomesh_cli.cli import main

    assert main(["sample", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for name in SEG_NAMES:
        assert name in text
    assert "voxel: segmentation voxel edge length (mm" in text
    assert "defects: seg-lv-defects bit mask" in text


def test_no_islands_requirement():
    from conftest import icosphere

    from cardiomesh_cli.mesh import Surface

    (bp, bt), (sp, st) = icosphere(10.0, 3), icosphere(0.5, 1, center=(30.0, 0.0, 0.0))
    s = Surface(np.vstack([bp, sp]), np.vstack([bt, st + len(bp)]))
    (msg,) = failures(s, ["no_islands"])
    assert msg.startswith("1 tiny disconnected islands")
    assert failures(default("seg-lv-cavity"), ["no_islands"]) == []
    assert failures(samples.generate("shell"), ["no_islands"]) == []     # two large components are no islands
