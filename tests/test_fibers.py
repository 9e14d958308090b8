"""cardiomesh fibers: LDRB fibres (Bayer et al. 2012) on tagged tetrahedral meshes.

Analytic checks on the thick-walled ellipsoidal LV (sample lv-tets: long axis x,
base at x = −6, apex towards +x, ENDO 20×8×8 mm, EPI 24×12×12 mm): the transmural
field is 0 on ENDO, 1 on EPI and increases along radial lines; the helix angle follows
the paper's rule from α_endo to α_epi; fibre, sheet and normal are unit and orthogonal;
rotating the mesh rotates the fibres.  openCARP ``.lon`` output and its round trip;
bad input.  With DOLFINx and fenicsx-ldrb available (see tests/test_dolfinx.py), the
fibres are compared with fenicsx-ldrb's on the same meshes.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.algorithms import fibers
from cardiomesh_cli.io import read_mesh, write_mesh
from conftest import DATA

ROOT = Path(__file__).resolve().parents[1]
LV = {"base": [5], "endo": [6], "epi": [7]}
BIV = {"base": [2], "endo": [3], "epi": [1], "rv_endo": [4]}


@pytest.fixture(scope="module")
def lv():
    from cardiomesh_cli.samples import generate

    return generate("lv-tets", size=1.5)          # ~8.9k tetrahedra, 2.4k points


@pytest.fixture(scope="module")
def biv():
    return read_mesh(DATA / "biv_tets.vtu")


def _run(mesh, tags, **kw):
    return fibers.ldrb(mesh, tags["base"], tags["endo"], tags["epi"], tags.get("rv_endo", []), **kw)


def _barycentric_probe(mesh, field, q):
    """P1 values of ``field`` at query points q (each inside some tetrahedron)."""
    X = mesh.points[mesh.cells]
    T = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], 2)   # (m, 3, 3)
    Tinv = np.linalg.inv(T)
    out = np.full(len(q), np.nan)
    for i, p in enumerate(q):        # a few hundred probe points, not a hot path
        lam = np.einsum("mij,mj->mi", Tinv, p - X[:, 0])
        bary = np.column_stack([1 - lam.sum(1), lam])
        inside = np.flatnonzero(bary.min(1) >= -1e-9)
        if len(inside):
            c = inside[0]
            out[i] = bary[c] @ field[mesh.cells[c]]
    return out


def test_transmural_field_is_0_on_endo_1_on_epi_and_monotone_along_radial_lines(lv):
    res = _run(lv, LV)
    phi = res.fields["epi"]
    endo, epi = fibers.face_nodes(lv, [6]), fibers.face_nodes(lv, [7])
    assert np.abs(phi[endo]).max() < 1e-12 and np.abs(phi[epi] - 1).max() < 1e-12
    assert phi.min() >= -1e-9 and phi.max() <= 1 + 1e-9            # maximum principle
    # radial lines x = const in the mid-wall region, from just outside ENDO to just inside EPI
    for x0 in (0.0, 5.0, 10.0):
        for th in np.linspace(0, 2 * np.pi, 7)[:-1]:
            r_in = 8.0 * np.sqrt(1 - (x0 / 20.0) ** 2)
            r_out = 12.0 * np.sqrt(1 - (x0 / 24.0) ** 2)
            r = np.linspace(r_in + 0.05, r_out - 0.05, 12)
            q = np.column_stack([np.full_like(r, x0), r * np.cos(th), r * np.sin(th)])
            v = _barycentric_probe(lv, phi, q)
            v = v[np.isfinite(v)]        # the faceted mesh may miss points right at the walls
            assert len(v) >= 8
            assert np.all(np.diff(v) > 0), (x0, th, v)
            assert v[0] < 0.25 and v[-1] > 0.75


def _analytic_helix(mesh, fiber):
    """Helix angle against the ellipsoid's own frame: circumferential c about the long
    axis x (oriented as LDRB's e0 = e1 × e2, apex→base × outward), the meridional
    component of the fibre signed towards the base (−x)."""
    x, y, z = mesh.points.T
    rho = np.hypot(y, z)
    c = np.column_stack([np.zeros_like(x), z, -y]) / np.maximum(rho, 1e-12)[:, None]
    fc = np.einsum("ij,ij->i", fiber, c)
    fm = fiber - fc[:, None] * c
    hel = np.degrees(np.arctan2(np.sign(-fm[:, 0]) * np.linalg.norm(fm, axis=1), fc))
    return (hel + 90) % 180 - 90


def _wrap(a):
    return (np.asarray(a) + 90) % 180 - 90


@pytest.mark.parametrize("alpha_endo, alpha_epi", [(60.0, -60.0), (40.0, -50.0)])
def test_helix_angle_goes_from_alpha_endo_to_alpha_epi(lv, alpha_endo, alpha_epi):
    res = _run(lv, LV, alpha_endo=alpha_endo, alpha_epi=alpha_epi, beta_endo=0.0, beta_epi=0.0)
    hel = _analytic_helix(lv, res.fiber)
    mid = (lv.points[:, 0] > 0) & (lv.points[:, 0] < 14)            # away from base and apex
    endo = np.zeros(lv.n_points, bool)
    endo[fibers.face_nodes(lv, [6])] = True
    epi = np.zeros(lv.n_points, bool)
    epi[fibers.face_nodes(lv, [7])] = True
    assert np.abs(_wrap(hel[mid & endo] - alpha_endo)).max() < 3.0
    assert np.abs(_wrap(hel[mid & epi] - alpha_epi)).max() < 3.0
    # across the wall: the paper's rule, bislerp(Q(α_endo), Q(α_w(e)), e) with
    # α_w(e) = α_endo(1 − e) + α_epi e: the shorter rotation, a fraction e of the way
    e = res.fields["epi"]
    aw = alpha_endo * (1 - e) + alpha_epi * e
    expected = _wrap(alpha_endo + e * _wrap(aw - alpha_endo))
    err = np.abs(_wrap(hel - expected))[mid]
    assert err.max() < 3.0 and np.median(err) < 0.5
    if abs(alpha_epi - alpha_endo) <= 90:   # no change of side: monotone from α_endo to α_epi
        bins = np.minimum((e[mid] * 10).astype(int), 9)
        med = np.array([np.median(hel[mid][bins == b]) for b in range(10) if np.any(bins == b)])
        assert len(med) >= 5 and np.all(np.diff(med) < 0), med
        assert med[0] < alpha_endo + 3 and med[-1] > alpha_epi - 3


@pytest.mark.parametrize("which", ["lv", "biv"])
@pytest.mark.parametrize("space", ["point", "cell"])
def test_fibre_sheet_normal_are_unit_and_orthogonal(lv, biv, which, space):
    mesh, tags = (lv, LV) if which == "lv" else (biv, BIV)
    res = _run(mesh, tags, space=space)
    n = mesh.n_points if space == "point" else mesh.n_cells
    f, s, nn = res.fiber, res.sheet, res.normal
    assert f.shape == s.shape == nn.shape == (n, 3)
    for v in (f, s, nn):
        assert np.all(np.isfinite(v))
        assert np.abs(np.linalg.norm(v, axis=1) - 1).max() < 1e-10
    for a, b in ((f, s), (f, nn), (s, nn)):
        assert np.abs(np.einsum("ij,ij->i", a, b)).max() < 1e-10
    assert np.abs(np.cross(f, s) - nn).max() < 1e-10        # right-handed


def test_biv_fields_and_septum(biv):
    res = _run(biv, BIV, space="point")
    F = res.fields
    lv_n, rv_n, epi_n = (fibers.face_nodes(biv, t) for t in ([3], [4], [1]))
    assert np.allclose(F["lv"][lv_n], 1) and np.allclose(F["rv"][rv_n], 1) and np.allclose(F["epi"][epi_n], 1)
    assert np.allclose(F["lv_rv"][lv_n], 1) and np.allclose(F["lv_rv"][rv_n], 0)
    # the three transmural fields share one Dirichlet set: they sum to 1 (partition of unity)
    assert np.abs(F["lv"] + F["rv"] + F["epi"] - 1).max() < 1e-9
    # on the LV endocardium the helix rule gives α_endo, on the RV endocardium −α_endo (α_s(d = 1))
    ab = F["apex_base"]
    assert ab[res.apex] == 0 and np.allclose(ab[fibers.face_nodes(biv, [2])], 1)


def _rotation(seed=3):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("space", ["point", "cell"])
def test_rotating_the_mesh_rotates_the_fibres(lv, space):
    R, t = _rotation(), np.array([3.0, -7.0, 11.0])
    a = _run(lv, LV, space=space)
    moved = lv.copy()
    moved.points = lv.points @ R.T + t
    b = _run(moved, LV, space=space)
    assert a.apex == b.apex
    for u, v in ((a.fiber, b.fiber), (a.sheet, b.sheet), (a.normal, b.normal)):
        cos = np.abs(np.einsum("ij,ij->i", u @ R.T, v))   # the fibre's sign is arbitrary
        assert np.degrees(np.arccos(np.clip(cos, 0, 1))).max() < 1e-4


def test_angle_rules_vectorised_match_single_frames():
    """bislerp of frames about one axis interpolates the angle (the shorter way)."""
    Q0 = np.repeat(np.eye(3)[None], 5, 0)
    a1, a2, t = np.full(5, 10.0), np.array([20.0, 50.0, 80.0, 95.0, 170.0]), np.full(5, 0.5)
    Q = fibers.bislerp(fibers.orient(Q0, a1, 0 * a1), fibers.orient(Q0, a2, 0 * a2), t)
    ang = np.degrees(np.arctan2(Q[:, 1, 0], Q[:, 0, 0]))
    assert np.allclose(_wrap(ang), _wrap(10 + 0.5 * _wrap(a2 - 10)), atol=1e-9)
    assert np.allclose(np.einsum("kij,kil->kjl", Q, Q), np.eye(3), atol=1e-12)


# ------------------------------------------------------------------ CLI, openCARP


def test_cli_writes_point_fibres_and_fields_with_tag_names(cli, tmp_path):
    out = tmp_path / "lvf.vtu"
    r = cli("--tag-names", "5=BASE,6=ENDO,7=EPI", "fibers", DATA / "lv_ellipsoid_tets.vtu", "-o", out,
            "--base", "BASE", "--endo", "ENDO", "--epi", "EPI", "--save-fields")
    assert r.code == 0, r.err
    m = read_mesh(out)
    for k in ("fiber", "sheet", "normal"):
        assert m.point_data[k].shape == (m.n_points, 3)
        assert np.abs(np.linalg.norm(m.point_data[k], axis=1) - 1).max() < 1e-10
    assert {"ldrb_apex_base", "ldrb_epi", "ldrb_lv"} <= set(m.point_data)
    ref = _run(read_mesh(DATA / "lv_ellipsoid_tets.vtu"), LV)
    assert np.allclose(m.point_data["fiber"], ref.fiber, atol=1e-12)


def test_lon_lines_follow_elem_order_and_survive_convert(cli, tmp_path):
    src = DATA / "lv_ellipsoid_tets.vtu"
    out = tmp_path / "lvf.pts"
    r = cli("fibers", src, "-o", out, "--base", "5", "--endo", "6", "--epi", "7", "--alpha-endo", "40",
            "--alpha-epi", "-50")
    assert r.code == 0, r.err
    lon = (tmp_path / "lvf.lon").read_text().splitlines()
    elem = (tmp_path / "lvf.elem").read_text().splitlines()
    assert lon[0].strip() == "2" and len(lon) - 1 == int(elem[0]) == len(elem) - 1
    fib = np.loadtxt(lon[1:])
    conn = np.array([ln.split()[1:5] for ln in elem[1:]], np.int64)
    mesh = read_mesh(src)
    ref = _run(mesh, LV, alpha_endo=40, alpha_epi=-50, space="cell")
    assert np.array_equal(conn, mesh.cells)             # .elem order is the mesh's tetrahedron order
    assert np.allclose(fib[:, :3], ref.fiber, atol=1e-8) and np.allclose(fib[:, 3:], ref.sheet, atol=1e-8)
    # openCARP -> VTU -> openCARP keeps them
    vtu, back = tmp_path / "rt.vtu", tmp_path / "rt.pts"
    assert cli("convert", out, vtu).code == 0
    m = read_mesh(vtu)
    assert np.allclose(m.cell_data["fibers"], ref.fiber, atol=1e-8)
    assert np.allclose(m.cell_data["sheets"], ref.sheet, atol=1e-8)
    assert cli("convert", vtu, back).code == 0
    assert np.allclose(np.loadtxt((tmp_path / "rt.lon").read_text().splitlines()[1:]), fib, atol=1e-8)


def _one_error(r):
    lines = [ln for ln in r.err.strip().splitlines() if ln.strip()]
    return r.code == 2 and len(lines) == 1 and lines[0].startswith("error:")


def test_cli_bad_input_exits_2(cli, tmp_path):
    src = DATA / "lv_ellipsoid_tets.vtu"
    out = tmp_path / "o.vtu"
    tags = ["--base", "5", "--endo", "6", "--epi", "7"]
    surf = tmp_path / "wall.vtp"
    write_mesh(read_mesh(src).boundary_surface(), surf)
    m = read_mesh(src)
    untagged = m.copy()
    untagged.face_tags = None
    untagged.faces = np.zeros((0, 3), np.int64)
    write_mesh(untagged, tmp_path / "untagged.vtu")
    nan = m.copy()
    nan.points[3] = np.nan
    write_mesh(nan, tmp_path / "nan.vtu")
    cases = [
        (surf, tags, "surface"),
        (tmp_path / "untagged.vtu", tags, "no tagged boundary faces"),
        (src, ["--base", "5", "--endo", "6", "--epi", "99"], "99"),
        (src, ["--base", "5", "--endo", "6", "--epi", "6"], "both"),
        (src, ["--base", "5", "--endo", "NOPE", "--epi", "7"], "NOPE"),
        (src, tags + ["--space", "face"], "--space"),
        (src, tags + ["--alpha-endo", "nan"], "alpha-endo"),
        (tmp_path / "nan.vtu", tags, ""),
        (tmp_path / "missing.vtu", tags, "no such file"),
    ]
    for path, args, word in cases:
        r = cli("fibers", path, "-o", out, *args)
        assert _one_error(r), (path, args, r.code, r.err)
        assert word.lower() in r.err.lower(), (word, r.err)
    assert not out.exists()


# ------------------------------------------------------------------ fenicsx-ldrb side by side


def _fenics_python():
    import test_dolfinx

    return test_dolfinx.PYTHON if test_dolfinx._ldrb_importable() else None


def ldrb_reference(python, mesh, markers, angles, tmp):
    """fenicsx-ldrb's f0, s0, n0 on ``mesh`` (through Gmsh), reordered to the mesh's points."""
    from scipy.spatial import cKDTree

    msh, npz = tmp / "m.msh", tmp / "ref.npz"
    write_mesh(mesh, msh)
    r = subprocess.run([python, str(ROOT / "benchmarks" / "ldrb_client.py"), str(msh), str(npz),
                        json.dumps(markers), json.dumps(angles)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    d = np.load(npz)
    dist, idx = cKDTree(d["x"]).query(mesh.points)
    assert dist.max() < 1e-9 * mesh.diagonal()
    return {k: d[k][idx] for k in ("f0", "s0", "n0")}


def line_angles(a, b):
    """Angles (degrees) between direction lines (the sign of a fibre is arbitrary)."""
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", a, b)), 0, 1)))


@pytest.mark.slow
@pytest.mark.parametrize("which", ["lv", "biv"])
def test_fibres_match_fenicsx_ldrb(lv, biv, which, tmp_path):
    """Same mesh, markers and angles: median angle between the fibre fields ≤ 5°
    (~30 s each, mostly fenicsx-ldrb's imports and JIT)."""
    python = _fenics_python()
    if python is None:
        pytest.skip("fenicsx-ldrb cannot be imported by a DOLFINx interpreter (make test-ldrb sets it up)")
    mesh, tags = (lv, LV) if which == "lv" else (biv, BIV)
    markers = {"base": tags["base"][0], "lv": tags["endo"][0], "epi": tags["epi"][0]}
    if "rv_endo" in tags:
        markers["rv"] = tags["rv_endo"][0]
    angles = {"alpha_endo": 60.0, "alpha_epi": -60.0, "beta_endo": -65.0, "beta_epi": 25.0}
    ref = ldrb_reference(python, mesh, markers, {f"{k}_lv": v for k, v in angles.items()}, tmp_path)
    res = _run(mesh, tags, **angles)
    for name, mine in (("f0", res.fiber), ("s0", res.sheet), ("n0", res.normal)):
        med = float(np.median(line_angles(ref[name], mine)))
        assert med <= 5.0, (name, med)


# ------------------------------------------------------------------ pictures and report


def _saturated_fraction(img):
    rgb = img.astype(float) / 255
    return float(np.mean((rgb.max(2) - rgb.min(2)) > 0.35))


def test_render_color_fiber_draws_glyphs_on_the_clipped_mesh(lv):
    from cardiomesh_cli.render import render

    m = fibers.with_fibres(lv, _run(lv, LV))
    clip = (np.array([9.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))
    plain = render(m, color="none", clip=clip, size=(400, 300), legend=False)
    glyphs = render(m, color="fiber", clip=clip, size=(400, 300), legend=False)
    assert _saturated_fraction(plain) < 0.005 < 0.02 < _saturated_fraction(glyphs)
    cells = fibers.with_fibres(lv, _run(lv, LV, space="cell"))
    assert _saturated_fraction(render(cells, color="fiber", clip=clip, size=(400, 300), legend=False)) > 0.02
    from cardiomesh_cli.errors import InputError

    with pytest.raises(InputError, match="no fibre array"):
        render(lv, color="fiber", size=(200, 150))


def test_report_shows_the_fibre_angle_histogram(lv, tmp_path):
    import re

    from cardiomesh_cli.report import build_report, fibre_angles

    m = fibers.with_fibres(lv, _run(lv, LV, alpha_endo=40.0, alpha_epi=-50.0), save_fields=True)
    depth, helix = fibre_angles(m)
    # the histogram's data: the helix angle (Laplace frame) from α_endo at depth 0 to α_epi at 1
    assert np.median(helix[depth < 1e-9]) == pytest.approx(40.0, abs=3)
    assert np.median(helix[depth > 1 - 1e-9]) == pytest.approx(-50.0, abs=3)
    assert fibre_angles(lv) is None
    write_mesh(m, tmp_path / "f.vtu")
    build_report([(read_mesh(tmp_path / "f.vtu"), tmp_path / "f.vtu")], tmp_path / "r.html")
    html = (tmp_path / "r.html").read_text()
    assert "fibres, clipped" in html
    plain = tmp_path / "p.html"
    build_report([(lv, tmp_path / "f.vtu")], plain)
    n_img = len(re.findall("data:image/png", html))
    assert n_img == len(re.findall("data:image/png", plain.read_text())) + 2   # fibre picture + histogram


# ------------------------------------------------------------------ the P1 kernels against plain references


def _reference_p1(pts, tets):
    """The P1 kernels as first written: row-layout gradients (np.cross), the stiffness
    by scipy's COO → CSR (16 entries per tetrahedron, duplicates summed)."""
    import scipy.sparse as sp

    x = pts[tets]
    e1, e2, e3 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0], x[:, 3] - x[:, 0]
    c23, c31, c12 = np.cross(e2, e3), np.cross(e3, e1), np.cross(e1, e2)
    det = np.einsum("ij,ij->i", e1, c23)
    g = np.stack([c23, c31, c12], 1) / det[:, None, None]
    grads = np.concatenate([-g.sum(1, keepdims=True), g], 1)
    vol = det / 6.0
    ke = (grads @ grads.transpose(0, 2, 1)) * np.abs(vol)[:, None, None]
    n = len(pts)
    K = sp.coo_matrix((ke.ravel(), (np.repeat(tets, 4, axis=1).ravel(), np.tile(tets, (1, 4)).ravel())),
                      shape=(n, n)).tocsr()
    return grads, vol, K


def _random_tets(seed, n, unused, shuffle):
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3)) * rng.uniform(0.1, 10.0, 3)
    tets = Delaunay(pts).simplices.astype(np.int64)
    # unused vertices and an arbitrary numbering: rows of K with no entries, unsorted corners
    perm = rng.permutation(n + unused) if shuffle else np.arange(n + unused)
    P = np.empty((n + unused, 3))
    P[perm[:n]] = pts
    P[perm[n:]] = rng.random((unused, 3))
    return P, perm[:n][tets]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(5, 120), unused=st.integers(0, 5), shuffle=st.booleans())
def test_p1_assembly_equals_the_coo_to_csr_reference(seed, n, unused, shuffle):
    pts, tets = _random_tets(seed, n, unused, shuffle)
    grads, vol, Kref = _reference_p1(pts, tets)
    g, v = fibers.tet_gradients(pts, tets)
    scale = np.abs(grads).max()
    assert np.abs(g - grads).max() <= 1e-12 * scale and np.abs(v - vol).max() <= 1e-14 * np.abs(vol).max()
    K = fibers.stiffness_matrix(pts, tets)
    Kref.sort_indices()
    assert K.has_sorted_indices
    assert np.array_equal(K.indptr, Kref.indptr) and np.array_equal(K.indices, Kref.indices)   # the pattern
    assert np.abs(K.data - Kref.data).max() <= 1e-12 * np.abs(Kref.data).max()
    lap = fibers.TetLaplace(pts, tets)
    assert abs(lap.K - K).max() == 0 and np.abs(lap.grads - g).max() == 0
    rng = np.random.default_rng(seed)
    u = rng.random((len(pts), 3))
    ref = np.einsum("mic,mid->mcd", u[tets], grads)
    assert np.abs(lap.cell_gradient(u) - ref).max() <= 1e-12 * scale
    assert np.abs(lap.cell_gradient(u[:, 1]) - ref[:, 1]).max() <= 1e-12 * scale
    assert np.abs(fibers.cell_gradient(pts, tets, u) - ref).max() <= 1e-12 * scale
    cv = rng.random((len(tets), 2, 3))
    wt, idx = np.repeat(np.abs(vol), 4), tets.ravel()
    with np.errstate(invalid="ignore", divide="ignore"):
        avg = np.stack([np.bincount(idx, wt * np.repeat(cv.reshape(len(tets), -1)[:, c], 4), len(pts))
                        for c in range(6)], 1) / np.bincount(idx, wt, len(pts))[:, None]
    got = lap.point_average(cv).reshape(len(pts), -1)
    used = np.isfinite(avg[:, 0])
    assert np.array_equal(np.isfinite(got[:, 0]), used) and np.abs(got[used] - avg[used]).max() <= 1e-14


def _reference_ldrb(mesh, tags):
    """LDRB fibres through the reference kernels: stiffness by COO → CSR, every Dirichlet
    problem by SuperLU (ψ with the apex fixed to 0 and the base to 1, instead of the
    Green's function of the factorisation of the base set), the rules of the module."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    P, T = mesh.points, mesh.cells
    grads, vol, K = _reference_p1(P, T)
    n = len(P)

    def solve(ids, vals, load=None):
        u = np.zeros((n, vals.shape[1]))
        u[ids] = vals
        free = np.setdiff1d(np.arange(n), ids)
        rhs = -(K[free][:, ids] @ vals) + (0 if load is None else load[free, None])
        u[free] = spsolve(sp.csc_matrix(K[free][:, free]), rhs).reshape(len(free), -1)
        return u

    base, lv, epi = (fibers.face_nodes(mesh, tags[k]) for k in ("base", "endo", "epi"))
    rv = fibers.face_nodes(mesh, tags["rv_endo"])
    mass = np.bincount(T.ravel(), np.repeat(np.abs(vol) / 4, 4), n)
    apex = int(np.argmax(solve(base, np.ones((len(base), 1)), mass)[:, 0]))
    psi = solve(np.r_[base, apex], np.r_[np.ones(len(base)), 0.0][:, None])[:, 0]
    ids = np.r_[lv, rv, epi]
    cols = np.zeros((len(ids), 3))
    cols[:len(lv), 1] = 1
    cols[len(lv):len(lv) + len(rv), 2] = 1
    cols[len(lv) + len(rv):, 0] = 1
    last = np.zeros(n, np.int64)                     # later sets win on shared nodes
    last[ids] = np.arange(len(ids))
    keep = last[ids] == np.arange(len(ids))
    sol = solve(ids[keep], cols[keep])
    U = np.stack([psi, sol[:, 1], sol[:, 0], sol[:, 2]], 1)
    Gc = np.einsum("mic,mid->mcd", U[T], grads)
    wt, idx = np.repeat(np.abs(vol), 4), T.ravel()
    G = np.stack([np.bincount(idx, wt * np.repeat(Gc.reshape(len(T), -1)[:, c], 4), n) for c in range(12)], 1)
    G = (G / np.bincount(idx, wt, n)[:, None]).reshape(n, 4, 3)
    Q = fibers.ldrb_frames(G[:, 0], G[:, 1], G[:, 2], U[:, 2], 60.0, -60.0, -65.0, 25.0,
                           lv=U[:, 1], rv=U[:, 3], grad_rv=G[:, 3])
    return apex, U, G, Q


def _frames_from_gradients(U, G, rel: float) -> np.ndarray:
    """Points whose frame depends on gradients above ``rel`` × their median: ∇ψ; ∇φ_epi
    unless φ_epi = 0; ∇φ_lv, ∇φ_rv unless φ_epi = 1, and only on their side of the septum
    (d < 1, d > 0).  Elsewhere the frame is round-off in any solver."""
    lv, epi, rv = U[:, 1], U[:, 2], U[:, 3]
    need = np.stack([np.ones(len(U), bool), (epi < 1) & ~((lv == 0) & (rv > 0)), epi > 0,
                     (epi < 1) & (rv > 0)], 1)
    nrm = np.linalg.norm(G, axis=2)
    return np.all(~need | (nrm > rel * np.median(nrm, axis=0)), axis=1)


def test_fibres_equal_the_reference_kernels_to_round_off(biv):
    """The fibres of the production kernels (edge assembly, CHOLMOD with the nested
    dissection ordering, the Green's function for ψ, factorisations shared) are those
    of plain scipy kernels to round-off: within 1e-6° wherever the field gradients are
    not round-off themselves (a vertex whose tetrahedra all lie on one Dirichlet
    surface has ∇φ ≈ 1e-17 there: its frame is noise in both)."""
    from cardiomesh_cli.kernels import laplace

    apex, U, G, Q = _reference_ldrb(biv, BIV)
    for nd in (False, True):
        mp = pytest.MonkeyPatch()
        if nd:
            mp.setattr(laplace, "ND_MIN_UNKNOWNS", 0)     # the ordering of the paper-scale meshes
        try:
            res = _run(biv, BIV, space="point", all_fields=False)
        finally:
            mp.undo()
        assert res.apex == apex and "lv_rv" not in res.fields
        got = np.stack([res.fields[k] for k in ("apex_base", "lv", "epi", "rv")], 1)
        assert np.abs(got - U).max() < 1e-10
        ok = _frames_from_gradients(U, G, 1e-9)
        assert ok.mean() > 0.95
        for k, v in enumerate((res.fiber, res.sheet, res.normal)):
            s = np.linalg.norm(np.cross(v[ok], Q[ok, :, k]), axis=1)
            assert np.degrees(np.arcsin(np.minimum(s, 1))).max() < 1e-6


@pytest.mark.parametrize("maxiter", [400, 1])
def test_large_meshes_solve_by_amg_cg_to_the_factorisations_fields(biv, monkeypatch, maxiter):
    """From ``ITERATIVE_MIN_UNKNOWNS`` unknowns (a 3-D factorisation's fill is beyond
    memory: 4.9M tetrahedra) the Laplace problems are solved by AMG-preconditioned CG:
    the fields within 1e-8 of the factorisation's, the fibres within 1e-4° where the
    gradients are not round-off, and no factorisation made; a solve that does not
    converge (here: one iteration allowed) is done by the factorisation instead."""
    pytest.importorskip("pyamg")
    from cardiomesh_cli.kernels import laplace

    apex, U, G, Q = _reference_ldrb(biv, BIV)
    calls = []
    real = laplace._cholesky
    monkeypatch.setattr(laplace, "_cholesky", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    monkeypatch.setattr(laplace, "ITERATIVE_MIN_UNKNOWNS", 0)
    monkeypatch.setattr(laplace, "ITERATIVE_MAXITER", maxiter)
    res = _run(biv, BIV, space="point", all_fields=False)
    assert (calls == []) == (maxiter > 1)
    assert res.apex == apex
    got = np.stack([res.fields[k] for k in ("apex_base", "lv", "epi", "rv")], 1)
    assert np.abs(got - U).max() < (1e-8 if maxiter > 1 else 1e-10)
    ok = _frames_from_gradients(U, G, 1e-6)
    assert ok.mean() > 0.9
    for k, v in enumerate((res.fiber, res.sheet, res.normal)):
        s = np.linalg.norm(np.cross(v[ok], Q[ok, :, k]), axis=1)
        assert np.degrees(np.arcsin(np.minimum(s, 1))).max() < 1e-4


def test_lv_rv_field_only_when_asked(biv, monkeypatch):
    """The rules do not use ``lv_rv``: without ``all_fields`` its factorisation is not
    made, and the fibres are the same bits."""
    from cardiomesh_cli.kernels import laplace

    calls = []
    real = laplace._cholesky
    monkeypatch.setattr(laplace, "_cholesky", lambda *a, **k: calls.append(a[0]) or real(*a, **k))
    full = _run(biv, BIV)
    n_full = len(calls)
    calls.clear()
    lean = _run(biv, BIV, all_fields=False)
    assert n_full == 3 and len(calls) == 2 and "lv_rv" in full.fields and "lv_rv" not in lean.fields
    for a, b in ((full.fiber, lean.fiber), (full.sheet, lean.sheet), (full.normal, lean.normal)):
        assert np.array_equal(a, b)


def test_dirichlet_sets_solved_in_forked_children_give_the_same_bits(biv, monkeypatch):
    """Large meshes solve the independent Laplace problems one per idle core (forked
    children): the same fields, fibres and apex bit for bit, errors raised here."""
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.kernels import parallel

    one = _run(biv, BIV)
    monkeypatch.setattr(fibers, "PARALLEL_MIN_POINTS", 0)
    monkeypatch.setenv("CARDIOMESH_THREADS", "2")
    forks = []
    real = parallel.forked_fill
    monkeypatch.setattr(parallel, "forked_fill", lambda *a: forks.append(a[2]) or real(*a))
    two = _run(biv, BIV)
    assert forks == [[[0], [2, 1]]] and parallel.LAST_FAILED_SHARES == 0    # ψ | lv_rv + transmural
    assert two.apex == one.apex and sorted(two.fields) == sorted(one.fields)
    for k in one.fields:
        assert np.array_equal(one.fields[k], two.fields[k]), k
    for a, b in ((one.fiber, two.fiber), (one.sheet, two.sheet), (one.normal, two.normal)):
        assert np.array_equal(a, b)
    base = biv.points[fibers.face_nodes(biv, BIV["base"])[0]]
    with pytest.raises(InputError, match="apex is on the base"):
        _run(biv, BIV, apex_point=base)
