"""Tag-preserving size-field remeshing (MMG)."""

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import quality, topology
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.algorithms.remeshing import remesh_surface
from cardiomesh_cli.kernels.rings import extract_rings
from cardiomesh_cli.validate import failures

from conftest import DATA  # noqa: E402  (the session's generated sample data)


@pytest.fixture(scope="module")
def wall():
    return read_mesh(DATA / "lv_ellipsoid_wall.vtp")


@pytest.fixture(scope="module")
def lv_open():
    return read_mesh(DATA / "lv_open_for_atrium.vtp")


def _tag_areas(s):
    a = topology.triangle_areas(s.points, s.triangles)
    return {int(t): float(a[s.tags == t].sum()) for t in np.unique(s.tags)}


def test_constant_size_closed_wall(wall):
    h = 1.2
    out = remesh_surface(wall, h)
    assert failures(out, ["closed", "manifold", "oriented", "outward", "no_degenerate",
                          "no_self_intersections"]) == []
    assert set(np.unique(out.tags)) == {5, 6, 7}
    # tag areas preserved (borders stay put) to 2 %
    a0, a1 = _tag_areas(wall), _tag_areas(out)
    for t in a0:
        assert abs(a1[t] - a0[t]) / a0[t] < 0.02
    # edges have the asked length (vmtk's are ~17 % short)
    L = quality.edge_lengths(out.points, out.triangles)
    assert 0.85 * h < np.median(L) < 1.1 * h
    assert quality.triangle_quality(out.points, out.triangles).min() > 0.3


def test_tag_border_stays_on_the_input_border(wall):
    out = remesh_surface(wall, 0.8, hausdorff=0.05)
    from cardiomesh_cli.kernels.distance import point_polyline_distance

    def border(s, a, b):
        info = topology.edge_info(s.triangles)
        tri_of = np.repeat(np.arange(s.n_cells), 3)
        e = info.halfedge_edge
        ta = np.zeros(len(info.edges), bool)
        tb = np.zeros(len(info.edges), bool)
        ta[e[s.tags[tri_of] == a]] = True
        tb[e[s.tags[tri_of] == b]] = True
        return info.edges[ta & tb]

    seg0 = border(wall, 6, 5)
    seg1 = border(out, 6, 5)
    assert len(seg1) > len(seg0)  # refined along the border
    d, _ = point_polyline_distance(out.points[np.unique(seg1)], wall.points, seg0)
    # MMG follows the smooth curve through the border vertices: off the input
    # polyline by at most its sagitta (20 vertices on r = 7.63: 0.094) + hausd
    assert d.max() < 0.094 + 0.05
    # and the curve is the analytic ring: plane x = -6, radius 7.63
    p = out.points[np.unique(seg1)]
    assert np.abs(p[:, 0] + 6).max() < 1e-6
    r = np.linalg.norm(p[:, 1:], axis=1)
    assert r.min() > 7.63 * np.cos(np.pi / 20) - 1e-6 and r.max() < 7.63 + 0.05


def test_open_ring_kept_exactly(lv_open):
    out = remesh_surface(lv_open, 0.7)
    r0, r1 = extract_rings(lv_open), extract_rings(out)
    assert len(r0) == len(r1) == 1
    assert r1[0].n_points == r0[0].n_points
    # same coordinates, bit for bit
    a = {tuple(p) for p in r0[0].points.tolist()}
    b = {tuple(p) for p in r1[0].points.tolist()}
    assert a == b
    assert failures(out, ["manifold", "oriented", "no_degenerate"]) == []


def test_size_array_grades_the_mesh(lv_open):
    s = lv_open.copy()
    x = s.points[:, 0]
    s.point_data["h"] = np.where(x > 5, 0.5, 1.5)
    s.point_data["f"] = 2 * s.points[:, 1] + 1
    out = remesh_surface(s, s.point_data["h"], gradation=2.0, hausdorff=0.2)
    L = quality.edge_lengths(out.points, out.triangles)
    e = topology.edge_info(out.triangles).edges
    mid = out.points[e].mean(1)
    fine = np.median(L[mid[:, 0] > 9])
    coarse = np.median(L[mid[:, 0] < 0])
    assert fine < 0.7 and coarse > 1.1
    # point arrays interpolated (linear function: error bounded by the geometric deviation)
    assert np.abs(out.point_data["f"] - (2 * out.points[:, 1] + 1)).max() < 0.2


def test_tags_only_leaves_the_rest_bit_identical(wall):
    out = remesh_surface(wall, 0.7, tags=[5])
    keep0 = wall.points[wall.triangles[wall.tags != 5]]
    keep1 = out.points[out.triangles[out.tags != 5]]
    assert np.array_equal(keep0, keep1)   # same triangles, same order, same coordinates
    assert np.array_equal(wall.tags[wall.tags != 5], out.tags[out.tags != 5])
    assert (out.tags == 5).sum() > (wall.tags == 5).sum()
    assert failures(out, ["closed", "manifold", "oriented", "no_degenerate", "no_self_intersections",
                          "no_coincident_vertices"]) == []


def test_cli(tmp_path, capsys):
    from cardiomesh_cli.cli import main

    src = DATA / "lv_ellipsoid_wall.vtp"
    out = tmp_path / "r.vtp"
    assert main(["remesh", str(src), "-o", str(out), "--size", "1.5", "--tags", "5,7"]) == 0
    r = read_mesh(out)
    assert failures(r, ["closed", "manifold", "oriented"]) == []
    bad = tmp_path / "bad.vtp"
    assert main(["remesh", str(src), "-o", str(bad), "--size", "1", "--tags", "42"]) == 2
    assert "42" in capsys.readouterr().err
    assert main(["remesh", str(src), "-o", str(bad)]) == 2
    assert main(["remesh", str(src), "-o", str(bad), "--size-array", "nope"]) == 2
    assert main(["remesh", str(src), "-o", str(bad), "--size", "-1"]) == 2
    assert main(["remesh", str(DATA / "bad" / "nonmanifold_edge.vtp"), "-o", str(bad), "--size", "1"]) == 2
    assert not bad.exists()


def test_cli_size_array(tmp_path):
    from cardiomesh_cli.cli import main

    s = read_mesh(DATA / "lv_open_for_atrium.vtp")
    s.point_data["h"] = np.full(s.n_points, 1.0)
    src = tmp_path / "in.vtp"
    write_mesh(s, src)
    out = tmp_path / "out.vtp"
    assert main(["remesh", str(src), "-o", str(out), "--size-array", "h", "--hausdorff", "0.1"]) == 0
    r = read_mesh(out)
    assert "h" in r.point_data
    assert np.allclose(r.point_data["h"], 1.0)


@pytest.mark.parametrize("how", ["whole", "tags", "region"])
def test_required_gradation_reaches_mmg_on_every_path(monkeypatch, wall, how):
    """``required_gradation`` (MMG's hgradreq) is passed to MMG whether the whole
    surface, some tags or a region of triangles is remeshed."""
    from cardiomesh_cli.algorithms import remeshing as remesh

    seen = []
    orig = remesh.mmgs_remesh
    monkeypatch.setattr(remesh, "mmgs_remesh",
                        lambda *a, **k: seen.append(k.get("required_gradation")) or orig(*a, **k))
    kw = {"whole": {}, "tags": {"tags": [int(np.unique(wall.tags)[0])]},
          "region": {"region": wall.tags == np.unique(wall.tags)[0]}}[how]
    remesh_surface(wall, 0.8, required_gradation=1.3, **kw)
    assert seen and all(g == 1.3 for g in seen)


def test_the_smooth_path_mends_the_few_triangles_mmg_leaves_poor(monkeypatch):
    """MMG on the (smooth, parametric) biv-wall at size 1 leaves a triangle of quality
    0.464 and 0.72 % of its triangles below 0.8; the quality pass after it
    (``SMOOTH_MIN_QUALITY``, then the worst-first stage) mends the ones below 0.8 locally:
    worst 0.722, 0.04 % below 0.8, tag areas and the surface's topology kept, a few hundred of
    57k triangles collapsed; without the pass, the 0.464 stays."""
    import numpy as np

    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.kernels import quality, topology
    from cardiomesh_cli.samples import generate

    s = generate("biv-wall")
    out = remeshing.remesh_surface(s, 1.0)
    q = quality.triangle_quality(out.points, out.triangles)
    assert q.min() >= 0.7 and (q < 0.8).mean() < 0.002
    L = quality.edge_lengths(out.points, out.triangles)
    assert ((L >= 0.5) & (L <= 2.0)).mean() >= 0.999
    info = topology.edge_info(out.triangles)
    assert (info.counts == 2).all() and not info.inconsistent.any()
    a0, a1 = topology.triangle_areas(s.points, s.triangles), topology.triangle_areas(out.points, out.triangles)
    for t in np.unique(s.tags):
        assert abs(a1[out.tags == t].sum() / a0[s.tags == t].sum() - 1) < 0.01, t
    monkeypatch.setattr(remeshing, "SMOOTH_MIN_QUALITY", 0.0)
    plain = remeshing.remesh_surface(s, 1.0)
    qp = quality.triangle_quality(plain.points, plain.triangles)
    assert qp.min() < 0.5 and (qp < 0.8).mean() > 0.005
    assert 0 <= len(plain.triangles) - len(out.triangles) < 0.03 * len(plain.triangles)   # local: a few collapses


def test_cli_min_quality_sets_the_quality_pass(cli, tmp_path):
    """``remesh --min-quality Q``: the quality pass's target (0 = none); the worst triangle of
    the lv-wall at size 1 follows it (below 0.7 with no pass, at least 0.7 at 0.7, higher
    still at 0.9); out of range: exit 2, one line naming the option."""
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels import quality
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.io import write_mesh

    src = tmp_path / "lv.vtp"
    write_mesh(generate("lv-wall"), src)
    worst = {}
    for q in ("0", "0.7", "0.9"):
        out = tmp_path / f"r{q}.vtp"
        r = cli("remesh", src, "--size", "1.0", "--min-quality", q, "-o", out)
        assert r.code == 0, r.err
        m = read_mesh(out)
        worst[q] = float(quality.triangle_quality(m.points, m.triangles).min())
    assert worst["0"] < 0.7 <= worst["0.7"] < worst["0.9"] and worst["0.9"] >= 0.8
    for bad in ("1.5", "-0.1"):
        r = cli("remesh", src, "--size", "1.0", "--min-quality", bad, "-o", tmp_path / "x.vtp")
        assert r.code == 2 and r.err.count("error:") == 1 and "--min-quality" in r.err


def test_smooth_remesh_collapses_the_short_edges_mmg_keeps_at_ridge_corners(monkeypatch):
    """The parametric lv-wall at size 4: MMG keeps the corners where the ridges it finds (the
    base's borders) zig-zag, 98.81 % of the edges in [h/2, 2h]; collapsed before the quality
    pass (``remeshing.SMOOTH_SHORT_COLLAPSE``): 99.81 %, the worst triangle unchanged.  (The CT
    LV blood pool at size 3, not in the repository: 97.76 -> 99.95 %.)"""
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.samples import generate

    h = 4.0
    s = generate("lv-wall")

    def figures(out):
        assert failures(out, ["closed", "manifold", "oriented", "no_self_intersections"]) == []
        L = quality.edge_lengths(out.points, out.triangles)
        a0 = topology.tag_areas(s.points, s.triangles, s.tags)
        a1 = topology.tag_areas(out.points, out.triangles, out.tags)
        return (float(np.mean((L >= h / 2) & (L <= 2 * h))), quality.triangle_quality(out.points, out.triangles).min(),
                max(abs(a1[t] / a0[t] - 1) for t in a0))

    inside, worst, area = figures(remesh_surface(s, h))
    assert inside >= 0.99 and worst >= 0.7                           # measured 99.81 %, 0.753
    monkeypatch.setattr(remeshing, "SMOOTH_SHORT_COLLAPSE", 0.0)
    before, worst0, area0 = figures(remesh_surface(s, h))
    assert before < 0.99 and worst >= worst0                         # measured 98.81 %, 0.753
    # (the base band's chords at h = 4 cost it 4.4 % either way; the collapses add at most 0.2 %)
    assert area <= area0 + 0.002


def test_the_passes_report_the_triangles_they_left_unchanged():
    """``improve_worst(return_kept=True)`` / ``collapse_short(return_kept=True)``: per output
    triangle the input triangle it is, unchanged (same corners, in order), else -1, exactly: the
    smooth quality pass tests only the pairs with a changed triangle for crossings."""
    from conftest import icosphere

    from cardiomesh_cli.kernels.sliver_cleanup import collapse_short, improve_worst

    P, T = icosphere(10.0, 3)
    P = P.copy()
    P[T[5, 0]] = 0.3 * P[T[5, 0]] + 0.7 * P[T[5, 1]]          # a short edge and poorer triangles
    P[T[400, 2]] = 0.4 * P[T[400, 2]] + 0.6 * P[T[400, 0]]
    G = np.ones(len(T), np.int32)
    h = float(np.median(quality.edge_lengths(P, T)))
    runs = [improve_worst(P, T, G, min_quality=0.85, return_kept=True),
            collapse_short(P, T, G, 0.6 * h, return_kept=True)]
    for r in runs:
        V, F, kept = r[0], r[1], r[-1]
        assert len(kept) == len(F) and (kept >= 0).any() and (kept < 0).any()
        same = {tuple(map(tuple, P[t].tolist())): i for i, t in enumerate(T)}
        found = np.array([same.get(tuple(map(tuple, V[f].tolist())), -1) for f in F])
        assert np.array_equal(kept, found)


def test_the_smooth_quality_pass_drops_a_crossing_made_in_a_changed_triangle(monkeypatch):
    """The crossing test after the smooth path's passes looks at the changed triangles only; a
    pass that pushes a point through the surface is still dropped (MMG's result returned)."""
    from conftest import icosphere

    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.kernels import sliver_cleanup

    P, T = icosphere(10.0, 3)
    G = np.ones(len(T), np.int32)

    def through(V, F, FR, **kw):
        V2 = V.copy()
        V2[0] = -1.5 * V2[0]                                  # through to the other side
        kept = np.where((F == 0).any(1), -1, np.arange(len(F)))
        return V2, F, FR, kept

    monkeypatch.setattr(remeshing, "SMOOTH_SHORT_COLLAPSE", 0.0)
    monkeypatch.setattr(sliver_cleanup, "improve_worst", through)
    V, F, FR = remeshing._smooth_quality_pass(P, T, P, T, G, 2.0, None, 0.99)
    assert V is P                                               # MMG's result, the pass dropped
    # the same move reported as no change is not looked at: the test is the changed triangles'
    monkeypatch.setattr(sliver_cleanup, "improve_worst", lambda V, F, FR, **kw: through(V, F, FR)[:3] + (np.arange(len(F)),))
    V, F, FR = remeshing._smooth_quality_pass(P, T, P, T, G, 2.0, None, 0.99)
    assert V is not P
