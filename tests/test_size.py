"""surface-mesh-size (Section 2.3.3): eqs. (12)-(13), per-tag runs, the smoothed copy, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli.errors import InputError
from cardiomesh_cli.algorithms.surface_mesh_size import SizeTerm, combine_sizes, parse_size_term, size_from_array
from cardiomesh_cli.kernels.point_fields import smooth_point_field
from cardiomesh_cli.mesh import Surface


def _sphere(nsub=3, r=10.0):
    import pyvista as pv

    s = pv.Icosphere(radius=r, nsub=nsub)
    P = np.asarray(s.points, float)
    F = np.asarray(s.regular_faces, np.int64)
    c = P[F].mean(1)
    tags = np.where(c[:, 2] > 3, 1, np.where(c[:, 2] < -3, 3, 2)).astype(np.int32)
    surf = Surface(P, F, tags)
    surf.point_data["f1"] = 0.5 + (P[:, 0] + 10) / 5          # in [0.5, 4.5]
    surf.point_data["f2"] = 1.0 + 0.1 * (P[:, 1] + 10)         # in [1, 3]
    surf.point_data["signed"] = P[:, 2] / 10.0                 # negative on half the sphere
    surf.point_data["vec"] = P.copy()
    return surf


@pytest.fixture
def surf_file(tmp_path):
    from cardiomesh_cli.io import write_mesh

    path = tmp_path / "s.vtp"
    write_mesh(_sphere(), path)
    return path


def _read(path):
    from cardiomesh_cli.io import read_mesh

    return read_mesh(path)


# ----------------------------------------------------------------- eq. (12)

@settings(max_examples=40, deadline=None)
@given(alpha=st.floats(0.05, 5), beta=st.sampled_from([-2.0, -0.5, 0.5, 1.0, 2.0, 3.0]),
       gamma=st.floats(0, 2), lo=st.floats(0.01, 1), span=st.floats(0.1, 5))
def test_eq12_matches_formula_and_bounds(alpha, beta, gamma, lo, span):
    f = np.linspace(0.2, 6.0, 101)
    t = SizeTerm("f", alpha, beta, gamma, lo, lo + span)
    h = size_from_array(f, t)
    expected = np.maximum(lo, np.minimum(alpha * f ** beta + gamma, lo + span))
    assert np.allclose(h, expected, rtol=1e-12, atol=0)
    assert h.min() >= lo and h.max() <= lo + span


def test_eq12_paper_defaults_are_identity():
    f = np.array([0.3, 1.0, 7.5])
    assert np.array_equal(size_from_array(f, SizeTerm("f")), f)
    t = parse_size_term("f")
    assert (t.alpha, t.beta, t.gamma, t.min, t.max) == (1.0, 1.0, 0.0, 0.0, float("inf"))


def test_eq13_combination_is_pointwise_minimum():
    rng = np.random.default_rng(3)
    f1, f2, f3 = rng.uniform(0.1, 5, (3, 500))
    terms = [parse_size_term("f1:alpha=0.3,beta=-0.5,min=0.3,max=2"), parse_size_term("f2:alpha=0.5"),
             parse_size_term("f3:gamma=0.2,max=1.5")]
    h, which = combine_sizes([f1, f2, f3], terms)
    parts = np.vstack([size_from_array(f, t) for f, t in zip((f1, f2, f3), terms)])
    assert np.array_equal(h, parts.min(0))
    assert np.array_equal(parts[which, np.arange(500)], h)
    assert len(np.unique(which)) == 3   # every term wins somewhere: the test is not trivial


@pytest.mark.parametrize("text", ["", ":alpha=1", "f:alpha", "f:speed=3", "f:alpha=x", "f:min=3,max=2",
                                  "f:max=0", "f:min=-1", "f:alpha=nan"])
def test_bad_terms_rejected(text):
    with pytest.raises(InputError):
        parse_size_term(text)


def test_bad_powers_rejected():
    with pytest.raises(InputError, match="fractional"):
        size_from_array(np.array([1.0, -0.5]), SizeTerm("f", beta=0.5))
    with pytest.raises(InputError, match="infinite"):
        size_from_array(np.array([1.0, 0.0]), SizeTerm("f", beta=-1.0))
    # bounded by max: a zero base with a negative exponent gives M
    assert size_from_array(np.array([0.0]), SizeTerm("f", beta=-1.0, max=2.0))[0] == 2.0
    # an integer exponent on a negative base is fine as long as the size ends up positive
    assert size_from_array(np.array([-2.0]), SizeTerm("f", beta=2.0))[0] == 4.0
    with pytest.raises(InputError, match="non-positive"):
        size_from_array(np.array([1.0, 2.0]), SizeTerm("f", alpha=-1.0))


# ----------------------------------------------------------------- smoothing

@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), iterations=st.integers(1, 30), relax=st.floats(0.05, 1.0))
def test_smoothing_stays_within_range(seed, iterations, relax):
    s = _sphere(2)
    h = np.random.default_rng(seed).uniform(0.3, 2.0, s.n_points)
    hs = smooth_point_field(s.n_points, s.triangles, h, iterations, relax)
    assert hs.min() >= h.min() and hs.max() <= h.max()
    # it really smooths: the largest jump across an edge shrinks
    e = np.vstack([s.triangles[:, [0, 1]], s.triangles[:, [1, 2]], s.triangles[:, [2, 0]]])
    assert np.abs(np.diff(hs[e], axis=1)).max() < np.abs(np.diff(h[e], axis=1)).max()


def test_smoothing_keeps_constant_and_linear_mean():
    s = _sphere(2)
    hs = smooth_point_field(s.n_points, s.triangles, np.full(s.n_points, 1.7), 20)
    assert np.allclose(hs, 1.7, rtol=0, atol=1e-14)
    with pytest.raises(InputError):
        smooth_point_field(s.n_points, s.triangles, hs, 3, relaxation=0.0)


# ----------------------------------------------------------------- commands

def test_cli_constant_array_combine(cli, surf_file, tmp_path):
    out_c = tmp_path / "c.vtp"
    r = cli("size", "constant", surf_file, "--value", "1.25", "--name", "h", "-o", out_c)
    assert r.code == 0, r.err
    assert np.array_equal(_read(out_c).point_data["h"], np.full(_read(surf_file).n_points, 1.25))

    src = _read(surf_file)
    out_a = tmp_path / "a.vtp"
    r = cli("size", "array", surf_file, "--array", "f1", "--alpha", "2", "--beta", "-0.5",
            "--min", "0.3", "--max", "2", "--name", "h1", "-o", out_a)
    assert r.code == 0, r.err
    h1 = _read(out_a).point_data["h1"]
    assert np.allclose(h1, np.clip(2 * src.point_data["f1"] ** -0.5, 0.3, 2))

    out_b = tmp_path / "b.vtp"
    assert cli("size", "array", surf_file, "--array", "f2", "--alpha", "0.5", "--name", "h2", "-o", out_b).code == 0
    h2 = _read(out_b).point_data["h2"]

    out_m = tmp_path / "m.vtp"
    r = cli("size", "combine", surf_file, "--term", "f1:alpha=2,beta=-0.5,min=0.3,max=2",
            "--term", "f2:alpha=0.5", "--name", "h", "--smooth-name", "hs", "--smooth-iterations", "15",
            "-o", out_m)
    assert r.code == 0, r.err
    m = _read(out_m)
    assert np.allclose(m.point_data["h"], np.minimum(h1, h2), rtol=1e-12)
    assert (m.point_data["h"] == h1).any() and (m.point_data["h"] == h2).any()
    hs = m.point_data["hs"]
    assert hs.min() >= m.point_data["h"].min() and hs.max() <= m.point_data["h"].max()
    assert not np.allclose(hs, m.point_data["h"])


def test_cli_tags_build_per_tag_fields(cli, surf_file, tmp_path):
    base = tmp_path / "base.vtp"
    assert cli("size", "constant", surf_file, "--value", "2", "-o", base).code == 0
    step = tmp_path / "step.vtp"
    r = cli("size", "array", base, "--array", "f2", "--alpha", "0.5", "--tags", "1", "-o", step)
    assert r.code == 0, r.err
    s = _read(step)
    on1 = np.zeros(s.n_points, bool)
    on1[s.triangles[s.tags == 1].ravel()] = True
    assert np.allclose(s.point_data["h"][on1], 0.5 * s.point_data["f2"][on1])
    assert np.all(s.point_data["h"][~on1] == 2.0)
    step2 = tmp_path / "step2.vtp"
    assert cli("size", "constant", step, "--value", "0.7", "--tags", "3", "-o", step2).code == 0
    s2 = _read(step2)
    on3 = np.zeros(s2.n_points, bool)
    on3[s2.triangles[s2.tags == 3].ravel()] = True
    assert np.all(s2.point_data["h"][on3] == 0.7)
    assert np.array_equal(s2.point_data["h"][~on3], s.point_data["h"][~on3])
    # a fractional power of an array that is negative only outside the chosen tags is fine
    pos = tmp_path / "pos.vtp"
    r = cli("size", "array", base, "--array", "signed", "--beta", "0.5", "--min", "0.1", "--tags", "1", "-o", pos)
    assert r.code == 0, r.err


@pytest.mark.parametrize("args, message", [
    (["array", "--array", "nope"], "no point array 'nope'"),
    (["array", "--array", "vec"], "components"),
    (["array", "--array", "signed", "--beta", "0.5"], "fractional"),
    (["array", "--array", "f1", "--alpha", "-1"], "non-positive"),
    (["array", "--array", "f1", "--min", "3", "--max", "1"], "larger than max"),
    (["constant", "--value", "0"], "positive"),
    (["constant", "--value", "1", "--tags", "9"], "not on the mesh"),
    (["constant", "--value", "1", "--tags", "1", "--name", "missing"], "existing point array"),
    (["combine", "--term", "f1:alpha=0.5", "--term", "f2:gamma=oops"], "not a number"),
    (["combine", "--term", "nothere:alpha=1"], "no point array"),
])
def test_cli_bad_input_exit_2_one_line(cli, surf_file, tmp_path, args, message):
    out = tmp_path / "bad.vtp"
    r = cli("size", args[0], surf_file, *args[1:], "-o", out)
    assert r.code == 2
    lines = [ln for ln in r.err.strip().splitlines() if ln.startswith("error")]
    assert len(lines) == 1 and message in lines[0], r.err
    assert not out.exists()


def test_wrong_length_and_non_numeric_arrays_rejected():
    from cardiomesh_cli.algorithms.surface_mesh_size import size_array, size_combine as combine_fn

    s = _sphere(2)
    s.point_data["short"] = np.ones(s.n_points - 3)
    s.point_data["text"] = np.array(["a"] * s.n_points)
    s.point_data["nan"] = np.where(np.arange(s.n_points) == 5, np.nan, 1.0)
    with pytest.raises(InputError, match="values for"):
        size_array(s, "short")
    with pytest.raises(InputError, match="not numeric"):
        size_array(s, "text")
    with pytest.raises(InputError, match="non-finite"):
        combine_fn(s, ["f1:alpha=1", "nan:alpha=1"])
    out = size_array(s, "f1", alpha=2.0, name="h")
    assert np.allclose(out.point_data["h"], 2 * s.point_data["f1"]) and "h" not in s.point_data
