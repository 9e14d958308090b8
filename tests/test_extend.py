"""harmonic-extension (Section 2.3.1): exactness, every boundary condition imposed, bad input."""

from __future__ import annotations

import numpy as np

from conftest import tube
import pytest

from cardiomesh_cli.algorithms.harmonic_extension import RingCondition, harmonic_extend
from cardiomesh_cli.mesh import Surface


def flat_patch(n=25, size=10.0, seed=0):
    """A jittered triangulated square in the plane z = 0 (one boundary ring)."""
    x = np.linspace(0, size, n)
    X, Y = np.meshgrid(x, x)
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(n * n)], 1)
    interior = (P[:, 0] > 0) & (P[:, 0] < size) & (P[:, 1] > 0) & (P[:, 1] < size)
    rng = np.random.default_rng(seed)
    P[interior, :2] += rng.uniform(-0.25, 0.25, (interior.sum(), 2)) * (size / (n - 1))
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    b, c, d = a + 1, a + n, a + n + 1
    F = np.vstack([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return P, F


def _tags_by(P, F, coord, cuts, values):
    c = P[F].mean(1)[:, coord]
    return np.asarray(values, np.int32)[np.searchsorted(np.asarray(cuts), c)]


def _on(F, tags, t, n):
    m = np.zeros(n, bool)
    m[F[tags == t].ravel()] = True
    return m


@pytest.mark.parametrize("robust", [False, True])
def test_linear_function_reproduced_on_flat_patch(robust):
    P, F = flat_patch()
    # known frame around an unknown square: Dirichlet on the whole inner border
    c = P[F].mean(1)
    frame = (c[:, 0] < 2) | (c[:, 0] > 8) | (c[:, 1] < 2) | (c[:, 1] > 8)
    tags = np.where(frame, 1, 2).astype(np.int32)
    lin = np.stack([3 * P[:, 0] - 2 * P[:, 1] + 0.5, P[:, 0] + P[:, 1], -P[:, 1]], 1)
    vals = np.where(_on(F, tags, 1, len(P))[:, None], lin, 123.0)   # garbage where unknown
    res = harmonic_extend(P, F, tags, vals, [1], robust=robust)
    unknown = ~_on(F, tags, 1, len(P))
    assert unknown.sum() > 100 and res.domain[unknown].all()
    assert np.abs(res.values - lin).max() < 1e-8
    # known strips left and right only: the top and bottom edges of the middle are Neumann,
    # where a function of x alone has zero normal derivative, so it is reproduced too
    tags2 = np.where((c[:, 0] < 2) | (c[:, 0] > 8), 1, 2).astype(np.int32)
    f = (2.5 * P[:, 0] - 1.0)[:, None]
    known2 = _on(F, tags2, 1, len(P))
    res2 = harmonic_extend(P, F, tags2, np.where(known2[:, None], f, 0.0), [1], robust=robust)
    assert np.abs(res2.values - f).max() < 1e-8


def test_every_condition_is_imposed_on_a_tube():
    P, F = tube()
    n = len(P)
    # z: [0,6) zero tag 5 | [6,24) unknown 2 | [24,30] known 3
    tags = _tags_by(P, F, 2, [6.0, 24.0], [5, 2, 3])
    vals = np.where(_on(F, tags, 3, n), 4.0, -7.0)[:, None]
    res = harmonic_extend(P, F, tags, vals, [3], [5])
    v = res.values[:, 0]
    known, zero = _on(F, tags, 3, n), _on(F, tags, 5, n) & ~_on(F, tags, 3, n)
    assert np.all(v[known] == 4.0) and np.all(v[zero] == 0.0)
    mid = ~known & ~zero
    # between a 0 ring at z=6 and 4 at z=24 the axisymmetric solution is linear in z
    assert np.allclose(v[mid], 4.0 * (P[mid, 2] - 6.0) / 18.0, atol=1e-6)
    assert v[mid].min() > 0 and v[mid].max() < 4.0

    # a constant on the z=0 ring (no zero tag now) wins over nothing: linear from 1.5 to 4
    tags = _tags_by(P, F, 2, [24.0], [2, 3])
    ring0 = np.flatnonzero(np.isclose(P[:, 2], 0.0))
    res = harmonic_extend(P, F, tags, vals, [3], rings=[RingCondition("R1", ring0, np.array([1.5]))])
    v = res.values[:, 0]
    assert np.all(v[ring0] == 1.5)
    assert np.allclose(v[P[:, 2] < 24 - 1e-9], 1.5 + 2.5 * P[P[:, 2] < 24 - 1e-9, 2] / 24.0, atol=1e-6)
    # Neumann on the free ring (the default): the extension is the constant 4
    res = harmonic_extend(P, F, tags, vals, [3])
    assert np.allclose(res.values[:, 0], 4.0, atol=1e-9)
    # a 0 ring (--dirichlet-rings): linear from 0 to 4
    res = harmonic_extend(P, F, tags, vals, [3], rings=[RingCondition("R1", ring0, None)])
    assert np.all(res.values[ring0, 0] == 0.0)
    assert np.allclose(res.values[:, 0][P[:, 2] < 23.9], 4.0 * P[P[:, 2] < 23.9, 2] / 24.0, atol=1e-6)


def test_ring_condition_next_to_zero_region_is_not_lost():
    """vmtk's failure mode: the zero condition overwrote the ring condition."""
    P, F = tube()
    n = len(P)
    # unknown band at both ends, known in the middle, a zero tag near the top ring
    tags = _tags_by(P, F, 2, [10.0, 14.0, 27.0], [2, 3, 2, 5])
    vals = np.where(_on(F, tags, 3, n), 2.0, 0.0)[:, None]
    ring0 = np.flatnonzero(np.isclose(P[:, 2], 0.0))
    res = harmonic_extend(P, F, tags, vals, [3], [5], rings=[RingCondition("R1", ring0, np.array([-3.0]))])
    v = res.values[:, 0]
    assert np.all(v[ring0] == -3.0)
    assert np.all(v[_on(F, tags, 5, n) & ~_on(F, tags, 2, n)] == 0.0)
    lower = P[:, 2] < 10 - 1e-9
    assert np.allclose(v[lower], -3.0 + 5.0 * P[lower, 2] / 10.0, atol=1e-6)
    upper = (P[:, 2] > 14 + 1e-9) & (P[:, 2] < 27 - 1e-9)
    assert np.allclose(v[upper], 2.0 - 2.0 * (P[upper, 2] - 14.0) / 13.0, atol=1e-6)


def _write(s, path):
    from cardiomesh_cli.io import write_mesh

    write_mesh(s, path)
    return path


def test_cli_extend_vector_and_scalar(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    P, F = tube()
    tags = _tags_by(P, F, 2, [24.0], [2, 3])
    s = Surface(P, F, tags)
    known = _on(F, tags, 3, len(P))
    s.point_data["disp"] = np.where(known[:, None], np.array([1.0, -2.0, 0.5]), np.nan)
    s.point_data["fibre"] = np.where(known, 3.0, np.nan)
    src = _write(s, tmp_path / "tube.vtp")
    out = tmp_path / "ext.vtp"
    r = cli("extend", src, "--arrays", "disp,fibre", "--from-tags", "3", "--ring-value", "near:0,0,0=1",
            "-o", out)
    assert r.code == 0, r.err
    e = read_mesh(out)
    d, f = e.point_data["disp"], e.point_data["fibre"]
    ring0 = np.isclose(P[:, 2], 0.0)
    assert d.shape == (len(P), 3) and np.all(np.isfinite(d)) and np.all(np.isfinite(f))
    assert np.all(d[ring0] == 1.0) and np.all(f[ring0] == 1.0)
    assert np.array_equal(d[known], s.point_data["disp"][known]) and np.all(f[known] == 3.0)
    below = P[:, 2] < 23.9
    assert np.allclose(d[below, 1], 1.0 - 3.0 * P[below, 2] / 24.0, atol=1e-6)
    assert np.allclose(f[below], 1.0 + 2.0 * P[below, 2] / 24.0, atol=1e-6)
    # a vector ring value for the vector array alone
    out2 = tmp_path / "ext2.vtp"
    r = cli("extend", src, "--arrays", "disp", "--from-tags", "3", "--ring-value", "near:0,0,0=0,0,1", "-o", out2)
    assert r.code == 0, r.err
    d2 = read_mesh(out2).point_data["disp"]
    assert np.array_equal(d2[ring0], np.tile([0.0, 0.0, 1.0], (ring0.sum(), 1)))


@pytest.mark.parametrize("args, message", [
    (["--arrays", "nope", "--from-tags", "3"], "no point array 'nope'"),
    (["--arrays", "f", "--from-tags", "9"], "not on the mesh"),
    (["--arrays", "f", "--from-tags", "3", "--ring-value", "R7=1"], "unknown ring"),
    (["--arrays", "f", "--from-tags", "3", "--ring-value", "R1=abc"], "not a number"),
    (["--arrays", "f", "--from-tags", "3", "--ring-value", "near:0,0,30=1"], "known"),
    (["--arrays", "f", "--from-tags", "3", "--zero-tags", "3"], "both"),
    (["--arrays", "f", "--from-tags", "2"], "no point array"),
    (["--arrays", "f,v", "--from-tags", "3", "--ring-value", "R1=0,0,1"], "components"),
])
def test_cli_extend_bad_input(cli, tmp_path, args, message):
    P, F = tube()
    tags = _tags_by(P, F, 2, [24.0], [2, 3])
    s = Surface(P, F, tags)
    s.point_data["f"] = P[:, 2].copy()
    s.point_data["v"] = P.copy()
    if args[1] == "f" and args[3] == "2":
        args = ["--arrays", "g", "--from-tags", "2"]
    src = _write(s, tmp_path / "tube.vtp")
    out = tmp_path / "x.vtp"
    r = cli("extend", src, *args, "-o", out)
    assert r.code == 2, r.err
    lines = [ln for ln in r.err.splitlines() if ln.startswith("error")]
    assert len(lines) == 1 and message in lines[0], r.err
    assert not out.exists()


def test_part_without_any_condition_is_an_error(cli, tmp_path):
    P, F = tube()
    tags = _tags_by(P, F, 2, [24.0], [2, 3])
    P2, F2 = flat_patch(8)
    P2 = P2 + [50.0, 0, 0]
    s = Surface(np.vstack([P, P2]), np.vstack([F, F2 + len(P)]), np.r_[tags, np.full(len(F2), 2)])
    s.point_data["f"] = s.points[:, 2].copy()
    out = tmp_path / "x.vtp"
    r = cli("extend", _write(s, tmp_path / "two.vtp"), "--arrays", "f", "--from-tags", "3", "-o", out)
    assert r.code == 2 and "touches no region" in r.err and not out.exists()


def test_ring_selector_parsing():
    from cardiomesh_plugins.extend import parse_ring_list, parse_ring_value

    assert parse_ring_list("R1,R3") == ["R1", "R3"]
    assert parse_ring_list("near:0,0,0,R2,tag:5") == ["near:0,0,0", "R2", "tag:5"]
    assert parse_ring_list("near:1,2,3;near:4,5,6") == ["near:1,2,3", "near:4,5,6"]
    assert parse_ring_value("near:0,0,30=1,0,0") == ("near:0,0,30", [1.0, 0.0, 0.0])
    assert parse_ring_value("R2=-0.5") == ("R2", [-0.5])


def test_cli_dirichlet_rings_and_zero_tags(cli, tmp_path):
    from cardiomesh_cli.io import read_mesh

    P, F = tube()
    n = len(P)
    # both rings free: z<6 unknown 2, [6,24) known 3, >= 24 unknown 4 with a zero band at the very top
    tags = _tags_by(P, F, 2, [6.0, 24.0, 28.0], [2, 3, 4, 5])
    s = Surface(P, F, tags)
    s.point_data["f"] = np.where(_on(F, tags, 3, n), 6.0, 99.0)
    src = _write(s, tmp_path / "tube.vtp")
    out = tmp_path / "e.vtp"
    r = cli("extend", src, "--arrays", "f", "--from-tags", "3", "--zero-tags", "5",
            "--dirichlet-rings", "near:0,0,0", "-o", out)
    assert r.code == 0, r.err
    f = read_mesh(out).point_data["f"]
    bottom = P[:, 2] < 6 - 1e-9
    assert np.all(f[np.isclose(P[:, 2], 0.0)] == 0.0)
    assert np.allclose(f[bottom], 6.0 * P[bottom, 2] / 6.0, atol=1e-6)
    top = (P[:, 2] > 24 + 1e-9) & (P[:, 2] < 28 - 1e-9)
    assert np.allclose(f[top], 6.0 * (28.0 - P[top, 2]) / 4.0, atol=1e-6)
    assert np.all(f[P[:, 2] >= 28 - 1e-9] == 0.0)
    # the same ring twice is a usage error
    r = cli("extend", src, "--arrays", "f", "--from-tags", "3", "--dirichlet-rings", "R1",
            "--ring-value", "near:0,0,0=1", "-o", tmp_path / "twice.vtp")
    assert r.code == 2 and "twice" in r.err and not (tmp_path / "twice.vtp").exists()


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), cut=st.floats(8.0, 22.0), ring=st.floats(-5.0, 5.0))
def test_maximum_principle_and_conditions_hold(seed, cut, ring):
    """Whatever the data: known values kept, ring value imposed, the extension
    bounded by its Dirichlet data (intrinsic-Delaunay weights are non-negative)."""
    P, F = tube(nu=24, nv=31)
    n = len(P)
    tags = _tags_by(P, F, 2, [cut], [2, 3])
    known = _on(F, tags, 3, n)
    vals = np.random.default_rng(seed).normal(size=(n, 2))
    ring0 = np.flatnonzero(np.isclose(P[:, 2], 0.0))
    res = harmonic_extend(P, F, tags, vals, [3], rings=[RingCondition("R1", ring0, np.array([ring, -ring]))])
    v = res.values
    assert np.array_equal(v[known], vals[known])
    assert np.all(v[ring0] == [ring, -ring])
    border = known & np.isin(np.arange(n), F[tags == 2].ravel())
    for k in range(2):
        data = np.concatenate([vals[border, k], v[ring0, k]])
        free = ~known
        assert v[free, k].min() >= data.min() - 1e-9 and v[free, k].max() <= data.max() + 1e-9
