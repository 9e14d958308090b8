"""The test suite's own sample data (``samplefiles.py``, made by ``cardiomesh
sample`` at the start of the session): every file reads, and ``info --json``
reports the tags, rings, volumes and defects its sample promises."""

from __future__ import annotations

import math

import pytest

from conftest import DATA
from samplefiles import FILES

from cardiomesh_cli.samples import SAMPLES


@pytest.mark.parametrize("fname", sorted(FILES))
def test_info_matches_sample(cli, fname):
    name, _, extra = FILES[fname]
    smp = SAMPLES[name]
    r = cli("info", DATA / fname, "--json", "--skip-self-intersections")
    assert r.code == 0, r.err
    d = r.json()
    if "--drop-tags" in extra:
        assert not d["tags"]
    elif smp.kind == "volume":
        assert d["kind"] == "volume"
        vol = {t["tag"] for t in d["volume_tags"]}
        assert vol | {t["tag"] for t in d["tags"]} == set(smp.tags)
        assert d["quality"]["tetra"]["min"] > 0
    else:
        assert {t["tag"] for t in d["tags"]} == set(smp.tags)
    if smp.kind == "surface":
        topo = d["topology"]
        assert topo["nonmanifold_edges"] == 0 and topo["inconsistent_edges"] == 0
        assert (topo["boundary_edges"] == 0) == smp.closed
        assert sum(r["points"] for r in d["rings"]) == topo["boundary_edges"]
        if smp.closed:
            assert topo["signed_volume"] > 0


def test_ring_facts(cli):
    d = cli("info", DATA / "lv_open_for_atrium.vtp", "--json").json()
    (ring,) = d["rings"]
    assert ring["label"] == "R1" and ring["points"] == 24 and ring["tag"] == 1
    assert ring["centroid"][0] == pytest.approx(-6.0, abs=1e-6)
    # a regular 24-gon inscribed in the ellipsoid's section at x = -6: radius 8 sqrt(1 - 0.3²) = 7.63 mm
    r = 8 * math.sqrt(1 - 0.3 ** 2)
    assert ring["perimeter"] == pytest.approx(2 * 24 * r * math.sin(math.pi / 24), rel=1e-2)
    d = cli("info", DATA / "atrium_open.vtp", "--json").json()
    assert [r["points"] for r in d["rings"]] == [32]
    d = cli("info", DATA / "lv_ellipsoid_endo_open.vtp", "--json").json()
    assert len(d["rings"]) == 1 and d["rings"][0]["centroid"][0] == pytest.approx(-6.0, abs=1e-6)


def test_volume_info(cli):
    d = cli("info", DATA / "lv_ellipsoid_wall.mesh", "--json").json()
    assert [t["tag"] for t in d["volume_tags"]] == [8]
    assert {t["tag"] for t in d["tags"]} == {5, 6, 7}
    # the analytic wall between the two truncated spheroids: 6045 mm³ (inscribed polyhedra: a little less)
    assert d["volume"] == pytest.approx(6045, rel=0.02)
    assert d["quality"]["tetra"]["min"] > 0
    assert d["defects"] == []


def test_whole_heart_template_overlaps_are_reported(cli):
    d = cli("info", DATA / "whole_heart_template.vtp", "--json").json()
    assert d["self_intersections"] > 0  # its structures touch and overlap, as a whole-heart template's do
    assert d["topology"]["components"] == 7
    assert d["rings"] == []


def test_info_tables_render(cli):
    r = cli("info", DATA / "lv_ellipsoid_wall.vtp")
    assert r.code == 0
    for word in ("tags", "topology", "quality", "no defects found"):
        assert word in r.out
