"""Every sample file reads, and ``info --json`` reports its tags and rings as the
data's MANIFEST.json records them."""

from __future__ import annotations

import pytest

from conftest import DATA

import json

MANIFEST = json.loads((DATA / "MANIFEST.json").read_text())
FILES = sorted(p for p in DATA.iterdir() if p.is_file() and p.suffix in (".vtp", ".vtu", ".msh", ".mesh", ".stl"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_info_matches_manifest(cli, path):
    r = cli("info", path, "--json", "--skip-self-intersections")
    assert r.code == 0, r.err
    d = r.json()
    m = MANIFEST.get(path.name, {})
    if m.get("n_points") is not None:
        assert d["points"] == m["n_points"]
    if m.get("tag_counts"):
        got = {str(t["tag"]): t["cells"] for t in (d["tags"] or d.get("volume_tags", []))}
        if d["kind"] == "volume" and not d["tags"]:
            got = {str(t["tag"]): t["cells"] for t in d["volume_tags"]}
        assert got == m["tag_counts"]
    if "boundary_edges" in m and m["boundary_edges"] is not None:
        assert d["topology"]["boundary_edges"] == m["boundary_edges"]
        assert d["topology"]["nonmanifold_edges"] == m["nonmanifold_edges"]
        assert d["topology"]["inconsistent_edges"] == m["orientation_conflicts"]
        rings = d["rings"]
        assert sum(r["points"] for r in rings) == m["boundary_edges"]
    if "signed_volume_mm3" in m:
        assert d["topology"]["signed_volume"] == pytest.approx(m["signed_volume_mm3"], rel=1e-4)


def test_ring_facts(cli):
    d = cli("info", DATA / "lv_open_for_atrium.vtp", "--json").json()
    (ring,) = d["rings"]
    assert ring["label"] == "R1" and ring["points"] == 24 and ring["tag"] == 1
    assert ring["centroid"][0] == pytest.approx(-6.0, abs=1e-6)
    # a regular 24-gon of radius 7.63 mm
    assert ring["perimeter"] == pytest.approx(2 * 24 * 7.63 * __import__("math").sin(__import__("math").pi / 24), rel=1e-2)
    d = cli("info", DATA / "atrium_open.vtp", "--json").json()
    assert [r["points"] for r in d["rings"]] == [32]
    d = cli("info", DATA / "whole_heart_template.vtp", "--json", "--skip-self-intersections").json()
    assert [(r["points"], r["tag"]) for r in d["rings"]] == [(160, 8)]


def test_volume_info(cli):
    d = cli("info", DATA / "lv_ellipsoid_wall.mesh", "--json").json()
    assert {t["tag"]: t["cells"] for t in d["volume_tags"]} == {8: 6394}
    assert {t["tag"]: t["cells"] for t in d["tags"]} == {5: 100, 6: 778, 7: 1296}
    assert d["volume"] == pytest.approx(6031, rel=0.01)
    assert d["quality"]["tetra"]["min"] > 0
    assert d["defects"] == []


def test_whole_heart_template_overlaps_are_reported(cli):
    d = cli("info", DATA / "whole_heart_template.vtp", "--json").json()
    assert d["self_intersections"] > 0  # its structures touch and overlap (data README)
    assert d["topology"]["components"] == 8


def test_info_tables_render(cli):
    r = cli("info", DATA / "lv_ellipsoid_wall.vtp")
    assert r.code == 0
    for word in ("tags", "topology", "quality", "no defects found"):
        assert word in r.out
