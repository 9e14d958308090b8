"""cardiomesh render: off-screen pictures that are not blank and show every tag's colour."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import DATA


def _read_png(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    img = mpimg.imread(str(path))
    return (np.asarray(img)[..., :3] * 255).round().astype(np.uint8)


@pytest.fixture(scope="module")
def biv():
    from cardiomesh_cli.io import read_mesh

    return read_mesh(DATA / "biv_wall.vtp")


def test_tag_picture_is_not_blank_and_shows_every_tag(biv):
    from cardiomesh_cli.render import color_fraction, non_background_fraction, render, tag_colors

    img = render(biv, color="tags", legend=False, size=(400, 300))
    assert img.shape == (300, 400, 3)
    assert non_background_fraction(img) > 0.15
    colors = tag_colors(biv.tags)
    assert sorted(colors) == [1, 2, 3, 4]
    fractions = {t: color_fraction(img, c) for t, c in colors.items()}
    for t, f in fractions.items():
        assert f > 0.003, (t, fractions)
    # the epicardium is by far the largest visible tag from the iso view
    assert fractions[1] == max(fractions.values())
    # a colour that is not a tag of this mesh does not appear
    assert color_fraction(img, (23, 190, 207)) < 1e-4


def test_tag_colours_are_fixed_across_pictures(biv):
    from cardiomesh_cli.render import PALETTE, tag_colors

    a = tag_colors([1, 2, 3, 4])
    b = tag_colors([3, 7])
    assert a[3] == b[3] == PALETTE[3]
    # a collision (1 and 21 share a palette slot) moves the later tag to the next free colour
    c = tag_colors([1, 21])
    assert c[1] == PALETTE[1] and c[21] != c[1]


@settings(max_examples=50, deadline=None)
@given(st.sets(st.integers(-1000, 100000), min_size=1, max_size=20))
def test_tag_colours_are_distinct_up_to_the_palette_size(tags):
    from cardiomesh_cli.render import tag_colors

    cols = tag_colors(list(tags))
    assert len(set(cols.values())) == len(tags)
    assert cols == tag_colors(sorted(tags, reverse=True))  # independent of order


def test_legend_column_shows_each_tag_colour_beside_the_mesh(biv):
    from cardiomesh_cli.render import LEGEND_FRACTION, non_background_fraction, render, tag_colors

    img = render(biv, color="tags", legend=True, size=(400, 300))
    assert img.shape == (300, 400, 3)
    column = img[:, int(400 * (1 - LEGEND_FRACTION)) + 2:]
    mesh_part = img[:, :int(400 * (1 - LEGEND_FRACTION))]
    assert non_background_fraction(mesh_part) > 0.15

    def exact(im, c):  # unshaded pixels of exactly the tag colour: the legend's swatches
        return int((np.abs(im.astype(int) - np.array(c)).max(-1) <= 2).sum())
    for t, c in tag_colors(biv.tags).items():
        assert exact(column, c) > 40, t
    # the column holds nothing but the legend (no mesh pixels): other colours are absent
    assert exact(column, (23, 190, 207)) == 0


def test_volume_clip_shows_the_volume_tag_inside(tmp_path, cli):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.render import color_fraction, tag_colors

    vol = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    cols = tag_colors([5, 6, 7, 8])
    whole, cut = tmp_path / "whole.png", tmp_path / "cut.png"
    assert cli("render", DATA / "lv_ellipsoid_wall.mesh", "-o", whole, "--no-legend", "--size", "320,240").code == 0
    r = cli("render", DATA / "lv_ellipsoid_wall.mesh", "-o", cut, "--no-legend", "--size", "320,240",
            "--clip", f"{vol.points[:, 0].mean()},0,0:0,1,0")
    assert r.code == 0, r.err
    a, b = _read_png(whole), _read_png(cut)
    assert a.shape == (240, 320, 3)
    # outside: the epicardium (7) is seen, the myocardium (8) and endocardium (6) are hidden
    assert color_fraction(a, cols[7]) > 0.05
    assert color_fraction(a, cols[8]) < 1e-3 and color_fraction(a, cols[6]) < 1e-3
    # the cut shows the wall's section (volume tag 8) and the endocardium inside
    assert color_fraction(b, cols[8]) > 0.02 and color_fraction(b, cols[6]) > 0.02


def test_colour_by_point_array_and_views_differ(biv):
    from cardiomesh_cli.render import non_background_fraction, render

    s = biv.copy()
    s.point_data["h"] = s.points[:, 2].copy()
    img = render(s, color="h", size=(320, 240), legend=False)
    assert non_background_fraction(img) > 0.1
    body = img[np.abs(img.astype(int) - 255).sum(-1) > 30].astype(float)
    # viridis: both the dark purple low end and the yellow high end appear
    assert (body[:, 2] > body[:, 0] + 40).mean() > 0.05 and (body[:, 0] > body[:, 2] + 60).mean() > 0.05
    top = render(s, color="tags", view="top", size=(320, 240), legend=False)
    front = render(s, color="tags", view="front", size=(320, 240), legend=False)
    assert np.abs(top.astype(int) - front.astype(int)).mean() > 10


@pytest.mark.parametrize("args, words", [
    (["--view", "diagonal"], ["unknown view 'diagonal'", "iso"]),
    (["--clip", "0,0:1,0,0"], ["--clip", "X,Y,Z:NX,NY,NZ"]),
    (["--color", "nosuch"], ["no array 'nosuch'"]),
    (["--size", "10x10"], ["--size"]),
])
def test_bad_options_exit_2_and_write_nothing(cli, tmp_path, args, words):
    out = tmp_path / "x.png"
    r = cli("render", DATA / "biv_wall.vtp", "-o", out, *args)
    assert r.code == 2
    for w in words:
        assert w in r.err
    assert not out.exists()
    r = cli("render", DATA / "biv_wall.vtp", "-o", tmp_path / "x.jpg")
    assert r.code == 2 and ".png" in r.err
