"""cardiomesh extract: sub-surfaces by tag and region boundaries of volume meshes."""

from __future__ import annotations

import numpy as np
import pytest

from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.validate import failures
from conftest import DATA


def test_extract_boundary_tags_from_volume(cli, tmp_path):
    out = tmp_path / "endo.vtp"
    r = cli("extract", DATA / "lv_ellipsoid_wall.mesh", "-o", out, "--tags", "6")
    assert r.code == 0, r.err
    s = read_mesh(out)
    wall = read_mesh(DATA / "lv_ellipsoid_wall.vtp")  # the .mesh's boundary triangles are exactly these
    assert s.n_cells == int((wall.tags == 6).sum()) and set(np.unique(s.tags)) == {6}
    assert len(np.unique(s.triangles)) == s.n_points  # compacted
    ref = read_mesh(DATA / "lv_ellipsoid_endo_open.vtp")
    from cardiomesh_cli.kernels.topology import triangle_areas
    assert triangle_areas(s.points, s.triangles).sum() == pytest.approx(triangle_areas(ref.points, ref.triangles).sum(), rel=1e-9)


def test_extract_region_boundary_is_closed_and_keeps_face_tags(cli, tmp_path):
    out = tmp_path / "all.vtp"
    r = cli("extract", DATA / "lv_ellipsoid_wall.mesh", "-o", out, "--volume-tags", "8", "--require-closed")
    assert r.code == 0, r.err
    s = read_mesh(out)
    assert failures(s, ["closed", "manifold", "outward"]) == []
    wall = read_mesh(DATA / "lv_ellipsoid_wall.vtp")
    counts = {int(t): int(c) for t, c in zip(*np.unique(wall.tags, return_counts=True))}
    assert {int(t): int(c) for t, c in zip(*np.unique(s.tags, return_counts=True))} == counts
    assert set(counts) == {5, 6, 7}


def test_extract_bad_input(cli, tmp_path):
    out = tmp_path / "x.vtp"
    r = cli("extract", DATA / "lv_ellipsoid_wall.mesh", "-o", out, "--tags", "99")
    assert r.code == 2 and "99" in r.err and not out.exists()
    r = cli("extract", DATA / "lv_ellipsoid_endo_open.vtp", "-o", out, "--require-closed")
    assert r.code == 2 and "not closed" in r.err and not out.exists()


def test_exclude_tags_reopens_a_cap(cli, tmp_path):
    out = tmp_path / "open.vtp"
    r = cli("extract", DATA / "lv_ellipsoid_endo_closed.vtp", "-o", out, "--exclude-tags", "101")
    assert r.code == 0, r.err
    d = cli("info", out, "--json").json()
    src = read_mesh(DATA / "lv_ellipsoid_endo_closed.vtp")
    rim = np.intersect1d(src.triangles[src.tags == 6], src.triangles[src.tags == 101])  # the cap's border
    assert [t["tag"] for t in d["tags"]] == [6] and len(d["rings"]) == 1 and d["rings"][0]["points"] == len(rim)
