"""Every malformed file in shared/data/bad is rejected with one clear line (exit 2)
or repaired and reported — never a traceback, never a partial output file."""

from __future__ import annotations

import pytest

from conftest import BAD

BAD_FILES = sorted(p for p in BAD.iterdir() if p.is_file())

# valid geometry: they fail only with the extra requirement named here
PASS_DEFAULT = {"open_hole.vtp": "closed", "wall_without_tags.vtp": "tags", "lv_wall_in_metres.vtp": None}
# expected words in the one-line reason
REASON = {
    "empty_file.vtp": "empty file", "empty_mesh.vtp": "no cells", "truncated.vtu": "truncated",
    "truncated.vtk": "no cells", "nonmanifold_edge.vtp": "non-manifold", "flipped_patch.vtp": "orientation",
    "inward_normals.vtp": "inward", "duplicate_vertices.vtp": "coincident", "duplicate_triangles.vtp": "duplicate",
    "degenerate_triangles.vtp": "degenerate", "nan_coordinates.vtp": "non-finite", "inf_coordinates.vtp": "non-finite",
    "self_intersecting_wall.vtp": "self-intersecting", "binary_stl_named.vtp": "not a VTK XML file",
    "gzip_named.vtk": "gzip", "random_bytes.vtu": "not a VTK XML file", "huge_index.vtk": "out of range",
    "huge_index.vtp": "out of range", "negative_index.vtk": "out of range", "inverted_tets.vtu": "inverted",
}
REPAIRABLE = {"duplicate_vertices.vtp", "duplicate_triangles.vtp", "degenerate_triangles.vtp",
              "flipped_patch.vtp", "inward_normals.vtp", "inverted_tets.vtu", "nonmanifold_edge.vtp"}


def test_every_bad_file_has_an_expectation():
    for p in BAD_FILES:
        assert p.name in PASS_DEFAULT or p.name in REASON, f"new bad file {p.name}: add its expected reason"


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.name)
def test_check_rejects_or_passes_as_documented(cli, path):
    r = cli("check", path)
    assert "Traceback" not in r.err
    if path.name in PASS_DEFAULT:
        assert r.code == 0, r.err
        need = PASS_DEFAULT[path.name]
        if need:
            r2 = cli("check", path, "--require", need)
            assert r2.code == 2
            assert need.rstrip("s") in r2.err.lower() or "not closed" in r2.err
        else:
            assert "metres" in r.err
        return
    assert r.code == 2, r.err
    lines = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert lines and all(str(path) in ln for ln in lines)
    assert any(REASON[path.name] in ln for ln in lines), lines


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.name)
def test_convert_never_writes_for_unreadable(cli, path, tmp_path):
    out = tmp_path / "out.vtu"
    r = cli("convert", path, out)
    assert "Traceback" not in r.err
    if r.code != 0:
        assert r.code == 2
        assert not out.exists()
        assert len([ln for ln in r.err.splitlines() if ln.startswith("error:")]) == 1
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.name)
def test_repair_fixes_or_names_the_problem(cli, path, tmp_path):
    out = tmp_path / ("fixed" + path.suffix)
    r = cli("repair", path, "-o", out)
    assert "Traceback" not in r.err
    if path.name in REPAIRABLE:
        assert r.code == 0, r.err
        assert cli("check", out).code == 0
    elif path.name in PASS_DEFAULT:
        assert r.code == 0
        assert "nothing to repair" in r.err
    else:
        assert r.code == 2
        assert not out.exists()


def test_info_describes_defects_with_exit_0(cli):
    r = cli("info", BAD / "flipped_patch.vtp", "--json")
    assert r.code == 0
    d = r.json()
    assert d["topology"]["consistently_oriented"] is False
    assert d["topology"]["inconsistent_edges"] == 26
    r = cli("info", BAD / "open_hole.vtp", "--json")
    d = r.json()
    assert d["topology"]["boundary_edges"] == 10 and len(d["rings"]) == 1
    r = cli("info", BAD / "lv_wall_in_metres.vtp", "--json")
    assert "metres" in r.json()["unit_hint"]


def test_info_exits_2_when_unreadable(cli):
    for name in ("empty_file.vtp", "huge_index.vtk", "random_bytes.vtu"):
        r = cli("info", BAD / name)
        assert r.code == 2 and "Traceback" not in r.err
