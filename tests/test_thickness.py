"""surface-thickness (Section 2.3.2, eqs. 10-11) and surface-thickening (Section 2.1.4, eqs. 2-3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.algorithms.surface_thickness import thickness_field, thickness_from_distances
from cardiomesh_cli.algorithms.surface_thickening import thicken_points
from cardiomesh_cli.mesh import Surface

from conftest import DATA  # noqa: E402  (the session's generated sample data)
INNER, OUTER = 1, 2


def _sphere(r, nsub, centre=(0.0, 0.0, 0.0), inward=False):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub, center=centre)
    F = np.asarray(s.regular_faces, np.int64)
    return np.asarray(s.points, float), (F[:, ::-1].copy() if inward else F)


def shell(ri=10.0, ro=12.0, nsub=4, offset=0.0) -> Surface:
    """Closed wall between two spheres, normals out of the wall: inner tag 1, outer tag 2."""
    Po, Fo = _sphere(ro, nsub)
    Pi, Fi = _sphere(ri, nsub, (offset, 0.0, 0.0), inward=True)
    return Surface(np.vstack([Po, Pi]), np.vstack([Fo, Fi + len(Po)]),
                   np.r_[np.full(len(Fo), OUTER), np.full(len(Fi), INNER)].astype(np.int32))


def _on(s, tag):
    m = np.zeros(s.n_points, bool)
    m[s.triangles[s.tags == tag].ravel()] = True
    return m


def _ref_distance(q, s, tag):
    """Independent reference: libigl's point-mesh squared distance (not the kernel's call)."""
    import igl

    F = s.triangles[s.tags == tag]
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(q), s.points, np.ascontiguousarray(F))
    return np.sqrt(d2)


@pytest.fixture(scope="module")
def biv():
    from cardiomesh_cli.io import read_mesh

    return read_mesh(DATA / "biv_wall.vtp")


def _write(s, path):
    from cardiomesh_cli.io import write_mesh

    write_mesh(s, path)
    return path


# ----------------------------------------------------------------- thickness

def test_eq10_eq11_formulas():
    d_ext, d1, d2 = np.array([0.0, 3.0, 5.0]), np.array([4.0, 0.0, 2.0]), np.array([6.0, 1.0, 0.0])
    assert np.array_equal(thickness_from_distances(d_ext, d1), [4.0, 3.0, 5.0])
    # epi point: nearest endo (4); LV point: min(RV 1, EPI 3) = 1 (septum); RV point: min(LV 2, EPI 5) = 2
    assert np.array_equal(thickness_from_distances(d_ext, d1, d2), [4.0, 1.0, 2.0])


def test_concentric_spheres_thickness_2_everywhere(cli, tmp_path):
    s = shell(nsub=4)
    res = thickness_field(s.points, s.triangles, s.tags, [INNER], [OUTER])
    assert res.tagged.all() and not res.extended.any()
    assert np.all(np.abs(res.thickness - 2.0) <= 0.02 * 2.0)
    out = tmp_path / "t.vtp"
    r = cli("thickness", _write(s, tmp_path / "shell.vtp"), "--internal", "1", "--external", "2", "-o", out)
    assert r.code == 0, r.err
    from cardiomesh_cli.io import read_mesh

    t = read_mesh(out).point_data["thickness"]
    assert np.allclose(t, res.thickness)


def test_biventricular_septum_is_lv_rv_distance(biv):
    lv, rv, epi = 3, 4, 1
    res = thickness_field(biv.points, biv.triangles, biv.tags, [lv], [epi], [rv])
    tau = res.thickness
    on_lv, on_rv, on_epi = _on(biv, lv), _on(biv, rv), _on(biv, epi)
    P = biv.points
    # LV endocardium: the septal part (nearer to the RV endocardium than to the epicardium)
    d_rv, d_epi = _ref_distance(P[on_lv], biv, rv), _ref_distance(P[on_lv], biv, epi)
    septum = d_rv < d_epi
    assert septum.sum() > 100 and (~septum).sum() > 100
    assert np.allclose(tau[on_lv][septum], d_rv[septum], rtol=1e-9, atol=1e-9)
    assert np.allclose(tau[on_lv][~septum], d_epi[~septum], rtol=1e-9, atol=1e-9)
    # RV side of the septum: distance to the LV endocardium
    d_lv, d_epi2 = _ref_distance(P[on_rv], biv, lv), _ref_distance(P[on_rv], biv, epi)
    assert (d_lv < d_epi2).sum() > 50
    assert np.allclose(tau[on_rv], np.minimum(d_lv, d_epi2), rtol=1e-9, atol=1e-9)
    # epicardium: distance to the nearer endocardium
    q = P[on_epi]
    assert np.allclose(tau[on_epi], np.minimum(_ref_distance(q, biv, lv), _ref_distance(q, biv, rv)), atol=1e-9)
    # eq. (10) with both cavities as one internal wall would give the septum the (larger) epicardial distance
    one = thickness_field(biv.points, biv.triangles, biv.tags, [lv, rv], [epi]).thickness
    assert (one[on_lv][septum] > tau[on_lv][septum] + 1.0).mean() > 0.5


def test_base_projection_and_harmonic(biv):
    base = 2
    pr = thickness_field(biv.points, biv.triangles, biv.tags, [3], [1], [4], extend="project")
    hm = thickness_field(biv.points, biv.triangles, biv.tags, [3], [1], [4], extend="harmonic")
    rest = pr.extended
    on_base = _on(biv, base)
    assert rest.sum() > 20 and np.all(on_base[rest])
    assert np.array_equal(pr.thickness[~rest], hm.thickness[~rest])
    # projection = the value at the nearest point of the walls' border (brute force over the border edges)
    walls = np.isin(biv.tags, [1, 3, 4])
    e = np.vstack([biv.triangles[:, [0, 1]], biv.triangles[:, [1, 2]], biv.triangles[:, [2, 0]]])
    own = np.tile(walls, 3)
    key = np.sort(e, 1)
    kw = {tuple(k) for k in key[own]}
    kb = {tuple(k) for k in key[~own]}
    border = np.array(sorted(kw & kb))
    A, B = biv.points[border[:, 0]], biv.points[border[:, 1]]
    q = biv.points[rest]
    t = np.clip(np.einsum("ijk,jk->ij", q[:, None] - A[None], B - A) / np.einsum("ij,ij->i", B - A, B - A), 0, 1)
    c = A[None] + t[..., None] * (B - A)[None]
    j = np.argmin(np.linalg.norm(q[:, None] - c, axis=2), axis=1)
    tj = t[np.arange(len(j)), j]
    expect = (1 - tj) * pr.thickness[border[j, 0]] + tj * pr.thickness[border[j, 1]]
    assert np.allclose(pr.thickness[rest], expect, atol=1e-9)
    # harmonic: maximum principle, and different from the projection
    lo, hi = pr.thickness[border].min(), pr.thickness[border].max()
    assert hm.thickness[rest].min() >= lo - 1e-9 and hm.thickness[rest].max() <= hi + 1e-9
    assert not np.allclose(hm.thickness[rest], pr.thickness[rest])


@pytest.mark.parametrize("args, message", [
    (["--internal", "3", "--external", "9"], "not on the mesh"),
    (["--internal", "3", "--external", "3"], "in both"),
    (["--internal", "3", "--external", "1", "--extend", "nearest"], "--extend"),
])
def test_thickness_bad_input(cli, tmp_path, args, message):
    out = tmp_path / "x.vtp"
    r = cli("thickness", DATA / "biv_wall.vtp", *args, "-o", out)
    assert r.code == 2 and message in r.err and not out.exists()


def test_open_surface_needs_both_walls(cli, tmp_path):
    s = shell(nsub=2)
    keep = ~((s.tags == OUTER) & (s.points[s.triangles].mean(1)[:, 2] > 10))  # a hole in the outer wall
    s = s.select_cells(keep)
    out = tmp_path / "x.vtp"
    r = cli("thickness", _write(s, tmp_path / "open.vtp"), "--internal", "1", "--external", "2", "-o", out)
    assert r.code == 2 and "not closed" in r.err and not out.exists()
    assert len([ln for ln in r.err.splitlines() if ln.startswith("error")]) == 1


# ----------------------------------------------------------------- thickening

def _recompute(s):
    return lambda P: thickness_field(P, s.triangles, s.tags, [INNER], [OUTER]).thickness


def test_thickening_thin_side_of_a_sphere_pair():
    s = shell(nsub=4, offset=1.5)     # wall 0.5 thick at +x, 3.5 at -x
    tau = _recompute(s)(s.points)
    assert tau.min() < 0.51
    sigma = 1.5
    res = thicken_points(s.points, s.triangles, tau, sigma, alpha=1.0)
    new = _recompute(s)(res.points)
    thin = tau < sigma
    assert new[thin].min() >= 0.9 * sigma
    assert np.array_equal(res.points[~thin], s.points[~thin])        # eq. (2): w = 0 where τ >= σ
    assert np.all(new >= tau - 1e-6)                                  # nowhere thinner


def test_thickening_exclude_and_alpha_two_moves_one_side():
    s = shell(nsub=4, offset=1.5)
    tau = _recompute(s)(s.points)
    movable = ~_on(s, OUTER)
    res = thicken_points(s.points, s.triangles, tau, 1.5, alpha=2.0, movable=movable)
    assert np.array_equal(res.points[~movable], s.points[~movable])
    new = _recompute(s)(res.points)
    assert new[tau < 1.5].min() >= 0.9 * 1.5


def test_thinning_with_invert():
    s = shell(nsub=4, offset=1.5)
    tau = _recompute(s)(s.points)
    res = thicken_points(s.points, s.triangles, tau, 2.5, invert=True)
    new = _recompute(s)(res.points)
    assert tau.max() > 3.4 and new.max() <= 2.5 * 1.1
    assert np.array_equal(res.points[tau <= 2.5], s.points[tau <= 2.5])


def test_iterating_meets_the_target_where_one_warp_does_not():
    from cardiomesh_cli.io import read_mesh

    lv = read_mesh(DATA / "lv_ellipsoid_wall.vtp")
    rec = lambda P: thickness_field(P, lv.triangles, lv.tags, [6], [7]).thickness  # noqa: E731
    tau = rec(lv.points)
    sigma = 5.0
    one = rec(thicken_points(lv.points, lv.triangles, tau, sigma).points)
    it = thicken_points(lv.points, lv.triangles, tau, sigma, iterations=6, recompute=rec)
    many = rec(it.points)
    below_one = (one < 0.99 * sigma).mean()
    below_many = (many < 0.99 * sigma).mean()
    assert below_one > 0.05 and below_many < 0.01 and many.min() > one.min()
    assert it.passes > 1 and it.history[-1] == pytest.approx(many[it.moved].min())


def test_cli_thicken(cli, tmp_path, biv, monkeypatch):
    from cardiomesh_cli.io import read_mesh

    s = shell(nsub=4, offset=1.5)
    s.point_data["thickness"] = _recompute(s)(s.points)
    src = _write(s, tmp_path / "shell.vtp")
    out = tmp_path / "thick.vtp"
    r = cli("thicken", src, "--array", "thickness", "--min", "1.5", "--internal", "1", "--external", "2",
            "--iterations", "3", "-o", out)
    assert r.code == 0, r.err
    t = read_mesh(out)
    assert t.point_data["thickness"].min() >= 0.99 * 1.5
    assert np.allclose(t.point_data["thickness"], _recompute(s)(t.points))
    # inward-oriented input is refused, nothing written
    inv = Surface(s.points, s.triangles[:, ::-1], s.tags, dict(s.point_data))
    bad = tmp_path / "bad.vtp"
    r = cli("thicken", _write(inv, tmp_path / "inward.vtp"), "--min", "1.5", "-o", bad)
    assert r.code == 2 and "inward" in r.err and not bad.exists()
    # iterating without the wall tags is a usage error
    r = cli("thicken", src, "--min", "1.5", "--iterations", "3", "-o", bad)
    assert r.code == 2 and "--internal" in r.err and not bad.exists()
    # σ far above the RV wall: the paper's warp folds the RV cavity (163 crossing pairs); the
    # crossing guard smooths the warp's directions there, and the result is written uncrossed
    from cardiomesh_cli.algorithms import surface_thickening as st
    from cardiomesh_cli.validate import self_intersections

    b = biv.copy()
    b.point_data["thickness"] = thickness_field(b.points, b.triangles, b.tags, [3], [1], [4]).thickness
    bsrc = _write(b, tmp_path / "biv.vtp")
    r = cli("thicken", bsrc, "--min", "6", "-o", out)
    assert r.code == 0, r.err
    assert len(self_intersections(read_mesh(out).points, b.triangles)) == 0
    # without the guard, a result that would self-intersect is not written
    monkeypatch.setattr(st, "UNFOLD_ROUNDS", 0)
    r = cli("thicken", bsrc, "--min", "6", "-o", bad)
    assert r.code == 2 and "self-intersecting" in r.err and not bad.exists()


def test_wall_rim_points_move_along_the_walls_normal():
    """With the wall tags, a moving point where a wall meets another tag (the lv-wall's base
    band, tag 5) goes along the normal of its wall's triangles only, not one tilted towards
    the band; every other point along its usual normal (the same bits)."""
    from cardiomesh_cli.algorithms.surface_thickening import thickening_displacement
    from cardiomesh_cli.kernels.topology import vertex_normals
    from cardiomesh_cli.samples import generate

    s = generate("lv-wall")
    P, T, G = s.points, s.triangles, s.tags
    tau = thickness_field(P, T, G, [6], [7]).thickness
    sigma = float(np.quantile(tau, 0.9))
    wall = np.isin(G, [6, 7])
    plain = thickening_displacement(P, T, tau, sigma)
    w = thickening_displacement(P, T, tau, sigma, normal_triangles=wall)
    on_band = np.zeros(len(P), bool)
    on_band[T[~wall].ravel()] = True
    rim = on_band & (tau < sigma) & np.isin(np.arange(len(P)), T[wall].ravel())
    assert rim.sum() > 10
    n_wall = vertex_normals(P, T[wall], "angle")
    unit = w[rim] / np.linalg.norm(w[rim], axis=1, keepdims=True)
    assert np.allclose(unit, n_wall[rim], atol=1e-12)
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", unit, plain[rim] / np.linalg.norm(plain[rim], axis=1,
                                                                                              keepdims=True)), -1, 1)))
    assert np.median(tilt) > 10            # the band's triangles tilted the plain normal
    assert np.allclose(np.linalg.norm(w[rim], axis=1), np.linalg.norm(plain[rim], axis=1))   # the same length
    assert np.array_equal(w[~rim], plain[~rim])


def test_biventricular_thickening_never_thinner(biv):
    rec = lambda P: thickness_field(P, biv.triangles, biv.tags, [3], [1], [4]).thickness  # noqa: E731
    tau = rec(biv.points)
    sigma = 4.0
    res = thicken_points(biv.points, biv.triangles, tau, sigma, iterations=6, recompute=rec)
    new = rec(res.points)
    from cardiomesh_cli.validate import failures

    from cardiomesh_cli.algorithms.surface_thickening import outward_check

    assert failures(Surface(res.points, biv.triangles), ["no_self_intersections"]) == []
    assert outward_check(res.points, biv.triangles) == []
    # the septum and the free walls get thicker and no point anywhere gets thinner
    # (vmtk's thickening makes a nested wall thinner); the target is met within 2%
    assert np.all(new >= tau - 1e-3 * sigma)
    assert new[tau < sigma].min() >= 0.98 * sigma


def test_outward_check_handles_nested_components():
    from cardiomesh_cli.algorithms.surface_thickening import outward_check

    s = shell(nsub=3)
    assert outward_check(s.points, s.triangles) == []          # inner sphere has negative volume: correct
    inner = s.tags == INNER
    wrong = s.triangles.copy()
    wrong[inner] = wrong[inner][:, ::-1]                        # inner normals into the material
    assert "1 of 2 closed component" in outward_check(s.points, wrong)[0]
    assert "2 of 2 closed component" in outward_check(s.points, s.triangles[:, ::-1])[0]
    open_s = s.select_cells(np.arange(s.n_cells) != 0)
    assert "not closed" in outward_check(open_s.points, open_s.triangles)[0]


def test_cli_thickness_harmonic_and_thicken_exclude(cli, tmp_path, biv):
    from cardiomesh_cli.io import read_mesh

    out = tmp_path / "t.vtp"
    r = cli("thickness", DATA / "biv_wall.vtp", "--internal", "3", "--internal2", "4", "--external", "1",
            "--extend", "harmonic", "--name", "tau", "-o", out)
    assert r.code == 0, r.err
    t = read_mesh(out)
    ref = thickness_field(biv.points, biv.triangles, biv.tags, [3], [1], [4], extend="harmonic").thickness
    assert np.allclose(t.point_data["tau"], ref) and np.all(t.point_data["tau"] > 0)
    # thicken with the epicardium excluded and α = 2 (the paper's septum recipe): epicardium untouched
    out2 = tmp_path / "k.vtp"
    r = cli("thicken", out, "--array", "tau", "--min", "4", "--alpha", "2", "--exclude-tags", "1",
            "--internal", "3", "--internal2", "4", "--external", "1", "-o", out2)
    assert r.code == 0, r.err
    k = read_mesh(out2)
    epi = _on(biv, 1)
    assert np.array_equal(k.points[epi], biv.points[epi])
    assert not np.allclose(k.points[~epi], biv.points[~epi])
    thin = (_on(biv, 3) | _on(biv, 4)) & ~epi & (t.point_data["tau"] < 4.0)
    assert thin.sum() > 50
    assert np.median(k.point_data["tau"][thin]) >= 0.9 * 4.0
    assert k.point_data["tau"][thin].mean() > t.point_data["tau"][thin].mean() + 0.3


def test_forked_distance_split_gives_identical_thickness(biv, monkeypatch):
    """The distance queries split over forked workers (shared mapping) give the
    one-process values bit for bit."""
    from cardiomesh_cli.algorithms import surface_thickness as fields

    lv, rv, epi = 3, 4, 1
    monkeypatch.setenv("CARDIOMESH_THREADS", "1")
    one = thickness_field(biv.points, biv.triangles, biv.tags, [lv], [epi], [rv]).thickness
    monkeypatch.setenv("CARDIOMESH_THREADS", "3")
    monkeypatch.setattr(fields, "THICKNESS_PARALLEL_MIN", 0)
    split = thickness_field(biv.points, biv.triangles, biv.tags, [lv], [epi], [rv]).thickness
    from cardiomesh_cli.kernels import parallel as distance

    assert distance.LAST_FAILED_SHARES == 0              # the children computed their shares
    assert np.array_equal(one, split)


# A staircased LV wall (the front of the lv-muscle pipeline on 1.5 mm voxels): the
# paper's warp moves the narrow base band at the wedge-shaped rim ~2.7 mm along vertex
# normals that differ by a few degrees from point to point, and before the crossing
# guard the thickened wall crossed itself there (2 pairs of band triangles).
STAIRCASED_WALL = """\
name: staircased-wall
vars: {voxel: 1.5}
steps:
  - {id: epi_raw, run: sample, in: lv-epi, with: {param: "r_epi_short=11", staircase: "${voxel}"}}
  - {id: epi, run: remesh, in: "@epi_raw", with: {size: 1.5, surface-kind: segmentation}}
  - {id: endo_raw, run: sample, in: lv-endo, with: {param: "r_epi_short=11", staircase: "${voxel}"}}
  - {id: endo, run: remesh, in: "@endo_raw", with: {size: 1.5, surface-kind: segmentation}}
  - {id: wall, run: connect boolean, in: ["@epi", "@endo"], with: {op: difference, clip-distance: 0.75, size: 1.5}}
  - {id: thick, run: thickness, in: "@wall", with: {internal: "2", external: "1"}, save: thick.vtp}
"""


def _staircased_wall(cli, tmp_path, sigma):
    """The wall of STAIRCASED_WALL with its thickness, and its plain warp to ``sigma`` (no
    unfolding: what the guard is measured against)."""
    from cardiomesh_cli.algorithms import surface_thickening as st
    from cardiomesh_cli.io import read_mesh

    spec = tmp_path / "wall.yaml"
    spec.write_text(STAIRCASED_WALL)
    r = cli("run", spec, "-o", tmp_path)
    assert r.code == 0, r.err
    s = read_mesh(tmp_path / "thick.vtp")
    plain = st.thicken_points(s.points, s.triangles, s.point_data["thickness"], sigma, iterations=3, unfold=False,
                              recompute=lambda P: thickness_field(P, s.triangles, s.tags, [2], [1]).thickness)
    return s, plain


def test_thickening_todays_staircased_wall_past_where_its_plain_warp_crosses(cli, tmp_path):
    """The same wall as the remesher makes it now: its plain warp crosses itself at σ = 5.5
    (9 pairs; at 4.5, 16 pairs, before a crease rebuild that shrinks the endocardium's cap was
    put back), and the thickening with the walls' rim normals reaches σ there with nothing
    smoothed and nothing crossing."""
    from cardiomesh_cli.algorithms.surface_thickening import outward_check, thicken_surface
    from cardiomesh_cli.validate import self_intersections

    sigma = 5.5
    s, plain = _staircased_wall(cli, tmp_path, sigma)
    assert len(self_intersections(plain.points, s.triangles)) > 0
    out, res = thicken_surface(s, array="thickness", sigma=sigma, iterations=6, internal=[2], external=[1])
    walls = np.unique(s.triangles[np.isin(s.tags, [1, 2])])
    assert res.smoothed == 0 and len(self_intersections(out.points, s.triangles)) == 0
    assert outward_check(out.points, s.triangles) == []
    assert out.point_data["thickness"][walls].min() >= 0.98 * sigma


def test_thickening_a_staircased_wall_does_not_cross_itself(cli, tmp_path, monkeypatch):
    from cardiomesh_cli.algorithms import remeshing
    from cardiomesh_cli.algorithms.surface_thickening import outward_check, thicken_surface
    from cardiomesh_cli.validate import self_intersections

    # the wall as the boolean connection made it before its remesh had the smooth path's
    # quality pass and the segmentation path its moves to ideal points, flips with moves and
    # 0.8 target, and before its bands were remeshed at a Hausdorff distance of 0.3 × size
    # (a worse band, whose plain thickening crosses itself: the case guarded here; with the
    # passes the plain warp no longer crosses at this σ, at 5.5 it does), before a crease
    # rebuild that shrinks a cap (the endocardium's, on these 1.5 mm voxels) was put back, and
    # before the short edges beside zig-zag ridges were collapsed
    from cardiomesh_cli.algorithms import boolean_connection
    from cardiomesh_cli.kernels import feature_smoothing, sliver_cleanup

    monkeypatch.setattr(boolean_connection, "BAND_HAUSDORFF", 0.1)
    monkeypatch.setattr(feature_smoothing, "SHARPEN_MAX_LOSS", 0.0)
    monkeypatch.setattr(remeshing, "STAIRCASE_SHORT_COLLAPSE", 0.0)

    monkeypatch.setattr(remeshing, "SMOOTH_MIN_QUALITY", 0.0)
    monkeypatch.setattr(remeshing, "STAIRCASE_MIN_QUALITY", 0.7)
    monkeypatch.setattr(sliver_cleanup, "STAGES", ())
    monkeypatch.setattr(sliver_cleanup, "WORST_FIRST", None)
    monkeypatch.setattr(sliver_cleanup, "_try_flip_relax", lambda *a: False)
    targets = sliver_cleanup._free_targets
    monkeypatch.setattr(sliver_cleanup, "_free_targets", lambda m, v, rows, moved=None: targets(m, v, rows, moved)[:1])
    sigma = 3.5
    s, plain = _staircased_wall(cli, tmp_path, sigma)
    tau = s.point_data["thickness"]
    kw = dict(array="thickness", sigma=sigma, iterations=6, internal=[2], external=[1])
    from cardiomesh_cli.algorithms import surface_thickening as st

    assert len(self_intersections(plain.points, s.triangles)) > 0   # the failure this guards against
    # the rim moving along the walls' own normals (WALL_NORMALS) no longer folds this band:
    # σ reached with nothing smoothed; the guard is exercised with the tilted rim normals
    out, res = thicken_surface(s, **kw)
    walls = np.unique(s.triangles[np.isin(s.tags, [1, 2])])
    assert res.smoothed == 0 and len(self_intersections(out.points, s.triangles)) == 0
    assert out.point_data["thickness"][walls].min() >= 0.98 * sigma
    monkeypatch.setattr(st, "WALL_NORMALS", False)
    out, res = thicken_surface(s, **kw)
    assert len(self_intersections(out.points, s.triangles)) == 0 and outward_check(out.points, s.triangles) == []
    assert 0 < res.smoothed < 50                                     # a local repair of the band only
    still = ~res.moved
    assert still.any() and np.array_equal(out.points[still], s.points[still])  # τ >= σ: untouched
    assert np.array_equal(res.moved, tau < sigma)
    # (the tilted rim normals can stall short of σ where the guard smoothed: 0.97 σ here)
    assert out.point_data["thickness"][walls].min() >= 0.95 * sigma
    assert out.point_data["thickness"][res.moved].min() >= 0.95 * sigma  # the band's projected τ

