"""Remeshing segmentation-like surfaces: a voxel staircase wall closed by a planar cap
with a jagged border (tests/seglike.py).  The figures asked of the remesher at size h:
≥ 99 % of the edges in [h/2, 2h], worst triangle ≥ 0.3, per-tag area kept, no tag
with more than 1.5× the triangles its area and h ask for."""

from __future__ import annotations

import numpy as np
import pytest

import seglike
from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.mesh import Surface
from cardiomesh_cli.algorithms.remeshing import (STAIRCASE_SIGN_CHANGE_FRACTION, crease_edges, remesh_surface, staircase_fraction)


@pytest.fixture(scope="module")
def cavity():
    return seglike.capped_cavity()


@pytest.fixture(scope="module")
def smooth_reference():
    """The same cavity smoothed until the staircase is gone: the voxel steps add ~6 %
    of area that is not the cavity's (a remesher that follows the shape and not the
    steps must lose it), so wall areas are compared with this surface."""
    return seglike.capped_cavity(smoothing_passes=100)


def tag_areas(s: Surface) -> dict[int, float]:
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


def asked_triangles(area: float, h: float) -> float:
    return area / (np.sqrt(3.0) / 4.0 * h * h)


@pytest.mark.parametrize("h", [1.0, 1.5, 2.5])
def test_remesh_segmentation_like_meets_the_figures(cavity, smooth_reference, h):
    out = remesh_surface(cavity, h)
    L = quality.edge_lengths(out.points, out.triangles)
    assert np.mean((L >= 0.5 * h) & (L <= 2.0 * h)) >= 0.99
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    before, after, ref = tag_areas(cavity), tag_areas(out), tag_areas(smooth_reference)
    assert set(after) == {seglike.WALL, seglike.CAP}
    assert abs(after[seglike.CAP] / before[seglike.CAP] - 1) < 0.02
    assert abs(after[seglike.WALL] / ref[seglike.WALL] - 1) < 0.02
    for t, a in after.items():
        n = int((out.tags == t).sum())
        assert 0.5 * asked_triangles(a, h) <= n <= 1.5 * asked_triangles(a, h), (t, n, asked_triangles(a, h))
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    assert topology.signed_volume(out.points, out.triangles) > 0


def test_mmg_defaults_overrefine_the_cap(cavity):
    """What the crease handling fixes: with MMG's defaults the jagged cap border is
    refined to a tenth of the size and graded into the cap."""
    h = 1.5
    out = remesh_surface(cavity, h, surface_kind="smooth")
    cap = out.tags == seglike.CAP
    assert cap.sum() > 1.5 * asked_triangles(tag_areas(out)[seglike.CAP], h)
    assert quality.edge_lengths(out.points, out.triangles).min() < 0.25 * h


def test_staircase_is_told_from_smooth_surfaces(cavity, smooth_reference):
    from conftest import icosphere, tube

    from cardiomesh_cli import samples

    assert staircase_fraction(cavity.points, cavity.triangles) > 2 * STAIRCASE_SIGN_CHANGE_FRACTION
    for P, F in (icosphere(10.0, 3), tube(), (smooth_reference.points, smooth_reference.triangles)):
        assert staircase_fraction(P, F) < STAIRCASE_SIGN_CHANGE_FRACTION
    wall = samples.generate("lv-wall")
    assert staircase_fraction(wall.points, wall.triangles) < STAIRCASE_SIGN_CHANGE_FRACTION


def test_crease_edges_are_the_cap_border_not_the_steps(cavity):
    E = crease_edges(cavity.points, cavity.triangles, cavity.tags, 60.0, 4.5)
    cap = cavity.tags == seglike.CAP
    border = topology.edge_info(cavity.triangles[cap]).edges[topology.edge_info(cavity.triangles[cap]).counts == 1]
    n = cavity.n_points
    key = lambda e: np.sort(e, 1)[:, 0] * n + np.sort(e, 1)[:, 1]  # noqa: E731
    assert set(key(E).tolist()) == set(key(border).tolist())


def test_remesh_only_the_cap_keeps_the_wall(cavity):
    h = 1.5
    out = remesh_surface(cavity, h, tags=[seglike.CAP])
    wall_in = cavity.triangles[cavity.tags == seglike.WALL]
    wall_out = out.triangles[out.tags == seglike.WALL]
    assert np.array_equal(out.points[wall_out], cavity.points[wall_in])
    # the cap's border is frozen (so the result conforms with the wall): its area is kept
    assert abs(tag_areas(out)[seglike.CAP] / tag_areas(cavity)[seglike.CAP] - 1) < 0.005
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()


def test_cli_remesh_says_segmentation(cavity, tmp_path, capsys):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import read_mesh, write_mesh

    src, dst = tmp_path / "cavity.vtp", tmp_path / "out.vtp"
    write_mesh(cavity, src)
    assert main(["remesh", str(src), "-o", str(dst), "--size", "1.5"]) == 0
    assert "segmentation-like" in capsys.readouterr().err
    out = read_mesh(dst)
    assert quality.triangle_quality(out.points, out.triangles).min() >= 0.3
    assert main(["remesh", str(src), "-o", str(dst), "--size", "1.5", "--surface-kind", "voxel"]) == 2
