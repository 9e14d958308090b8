"""cardiomesh report: one self-contained HTML file with pictures, tag tables,
quality histograms and provenance."""

from __future__ import annotations

import base64
import io
import json
import re

import numpy as np
import pytest

from conftest import DATA


def _images(html: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    out = []
    for alt, b64 in re.findall(r'<img alt="([^"]*)" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html):
        img = mpimg.imread(io.BytesIO(base64.b64decode(b64)), format="png")
        out.append((alt, (np.asarray(img)[..., :3] * 255).round().astype(np.uint8)))
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A report on a surface with a size field (written by cardiomesh, so with provenance)
    and on a tagged volume mesh."""
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.options import save

    tmp = tmp_path_factory.mktemp("report")
    s = read_mesh(DATA / "biv_wall.vtp")
    s.point_data["h"] = 1.0 + 0.02 * (s.points[:, 2] - s.points[:, 2].min())
    surf = tmp / "biv_h.vtp"
    save(s, surf, inputs=[DATA / "biv_wall.vtp"])
    out = tmp / "report.html"
    rc = main(["report", str(surf), str(DATA / "lv_ellipsoid_wall.mesh"), "-o", str(out), "--title", "QC"])
    assert rc == 0
    return out.read_text(), s, read_mesh(DATA / "lv_ellipsoid_wall.mesh")


def test_report_is_self_contained(report):
    html, _, _ = report
    assert html.startswith("<!DOCTYPE html>") and "<title>QC</title>" in html
    # nothing loaded from elsewhere: every image is embedded
    assert not re.search(r'(src|href)="(?!data:)', html)
    assert html.count("<section>") == 2


def test_pictures_by_tag_size_field_and_clip_are_embedded_and_not_blank(report):
    from cardiomesh_cli.render import color_fraction, non_background_fraction, tag_colors

    html, s, vol = report
    imgs = _images(html)
    alts = [a for a, _ in imgs]
    # surface: tags, size field, 2 histograms; volume: tags, clipped tags, 2 histograms
    assert alts.count("tags") == 2 and alts.count("size field h") == 1
    assert sum(a.startswith("tags, clipped") for a in alts) == 1 and alts.count("histogram") == 4
    for alt, img in imgs:
        assert non_background_fraction(img) > 0.05, alt
    surf_tags = imgs[alts.index("tags")][1]
    for t, c in tag_colors(s.tags).items():
        assert color_fraction(surf_tags, c) > 0.003, t
    clipped = imgs[[i for i, a in enumerate(alts) if a.startswith("tags, clipped")][0]][1]
    cols = tag_colors([5, 6, 7, 8])
    assert color_fraction(clipped, cols[8]) > 0.01  # the myocardium's section


def test_tag_table_areas_and_volumes(report):
    from cardiomesh_cli.kernels import topology

    html, s, vol = report
    areas = topology.triangle_areas(s.points, s.triangles)
    for t in (1, 2, 3, 4):
        sel = s.tags == t
        row = re.search(rf'</span> {t}</td><td class="l">surface</td><td>(\d+)</td><td>([\d.e+-]+)</td>', html)
        assert row, t
        assert int(row.group(1)) == int(sel.sum())
        assert float(row.group(2)) == pytest.approx(areas[sel].sum(), rel=1e-5)
    row = re.search(r'</span> 8</td><td class="l">volume</td><td>(\d+)</td><td></td><td>([\d.e+-]+)</td>', html)
    assert int(row.group(1)) == vol.n_cells
    assert float(row.group(2)) == pytest.approx(np.abs(topology.tet_volumes(vol.points, vol.cells)).sum(), rel=1e-5)
    assert float(row.group(2)) == pytest.approx(6031, rel=1e-3)  # the README's wall volume


def test_quality_checks_and_provenance(report):
    from cardiomesh_cli.kernels.quality import triangle_quality

    html, s, _ = report
    qmin = float(re.search(r"triangle quality[^<]*</td><td>([\d.e+-]+)</td>", html).group(1))
    assert qmin == pytest.approx(triangle_quality(s.points, s.triangles).min(), rel=1e-5)
    assert "closed: <span class=\"ok\">ok</span>" in html and "conforming: <span class=\"ok\">ok</span>" in html
    prov = html.split("<h3>Provenance</h3>")[1]
    assert "from file metadata" in prov and "biv_wall.vtp" in prov and "sha256" in prov
    # the Medit file was written by `cardiomesh sample lv-tets`: its provenance says so
    assert "lv-tets" in html.split("<h3>Provenance</h3>")[2]


def test_failing_checks_are_reported(cli, tmp_path):
    out = tmp_path / "r.html"
    r = cli("report", DATA / "bad" / "open_hole.vtp", "-o", out)
    assert r.code == 0, r.err
    html = out.read_text()
    assert re.search(r'closed: <span class="bad">[^<]*boundary', html)


@pytest.mark.parametrize("args, word", [
    (["{d}/biv_wall.vtp", "-o", "{t}/r.txt"], ".html"),
    (["{d}/nope.vtp", "-o", "{t}/r.html"], "nope.vtp"),
    (["{d}/biv_wall.vtp", "-o", "{t}/r.html", "--size-array", "h"], "no array 'h'"),
    (["{d}/bad/empty_file.vtp", "-o", "{t}/r.html"], "empty"),
])
def test_bad_input_exits_2_without_output(cli, tmp_path, args, word):
    args = [a.format(d=DATA, t=tmp_path) for a in args]
    r = cli("report", *args)
    assert r.code == 2 and word in r.err
    assert not list(tmp_path.glob("r.*"))
