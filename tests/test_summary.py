"""cardiomesh_cli.summary (what ``info`` reports) and the blocked kernels it uses:
the same facts, to the bit, as the straightforward whole-array formulas they replace,
across block boundaries (the block sizes are shrunk so that small meshes cross them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.kernels import cells, quality, topology
from cardiomesh_cli.mesh import Surface, VolumeMesh
from cardiomesh_cli.summary import _sums_by_tag, describe
from conftest import icosphere


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks of 7 cells: every kernel crosses many block boundaries."""
    monkeypatch.setattr(topology, "TET_CHUNK", 7)
    monkeypatch.setattr(cells, "KEY_CHUNK", 7)


def cube_tets(n: int = 4, jitter: float = 0.1, seed: int = 0) -> VolumeMesh:
    """A jittered n³ grid of cubes, 6 positive tetrahedra each, two volume tags and
    the boundary triangles tagged by side."""
    g = np.stack(np.meshgrid(*[np.arange(n + 1.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    g += np.random.default_rng(seed).uniform(-jitter, jitter, g.shape)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    c = np.stack([idx[:-1, :-1, :-1], idx[1:, :-1, :-1], idx[1:, 1:, :-1], idx[:-1, 1:, :-1],
                  idx[:-1, :-1, 1:], idx[1:, :-1, 1:], idx[1:, 1:, 1:], idx[:-1, 1:, 1:]], -1).reshape(-1, 8)
    split = [(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)]
    tets = np.concatenate([c[:, list(s)] for s in split])
    vol = topology.tet_volumes(g, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    bf, _ = topology.tet_boundary_faces(tets)
    side = np.argmax(np.abs(g[bf].mean(1) - n / 2), axis=1)
    vt = np.where(g[tets].mean(1)[:, 0] < n / 2, 1, 2)
    return VolumeMesh(g, tets, "tetra", vt, bf, side + 10)


# ----------------------------------------------------------------- reference formulas


def ref_tet_volumes(points, tets):
    p = points[tets]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def ref_tet_quality(points, tets):
    p = points[tets]
    vol = ref_tet_volumes(points, tets)
    s = sum(((p[:, i] - p[:, j]) ** 2).sum(1) for i, j in ((1, 0), (2, 0), (3, 0), (2, 1), (3, 1), (3, 2)))
    q = np.divide(12.0 * (3.0 * np.abs(vol)) ** (2.0 / 3.0), s, out=np.zeros_like(s), where=s > 0)
    return np.sign(vol) * q


def ref_triangle_quality(points, tris):
    p = points[tris]
    e0, e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(e0, -e2), axis=1)
    s = (e0 ** 2).sum(1) + (e1 ** 2).sum(1) + (e2 ** 2).sum(1)
    return np.divide(4.0 * np.sqrt(3.0) * area, s, out=np.zeros_like(s), where=s > 0)


def ref_edge_lengths(points, c):
    k = c.shape[1]
    e = np.concatenate([c[:, [i, j]] for i in range(k) for j in range(i + 1, k)])
    e = np.unique(np.sort(e, axis=1), axis=0)
    return np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)


def random_cells(k: int, m: int = 500, n: int = 60, seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * [100.0, 1.0, 0.01], rng.integers(0, n, (m, k))


# ----------------------------------------------------------------- kernels


@pytest.mark.parametrize("dtype", [np.int64, np.int32])
def test_tet_kernels_have_the_bits_of_the_whole_array_formulas(small_blocks, dtype):
    for p, t in (random_cells(4), (cube_tets().points, cube_tets().cells)):
        t = t.astype(dtype)
        ref_v = ref_tet_volumes(p, t)
        assert np.array_equal(topology.tet_volumes(p, t), ref_v)
        v, q = quality.tet_volumes_quality(p, t)
        assert np.array_equal(v, ref_v) and np.array_equal(q, ref_tet_quality(p, t))
        assert np.array_equal(quality.tet_quality(p, t, ref_v), q)
        assert np.array_equal(quality.edge_lengths(p, t), ref_edge_lengths(p, t))


def test_triangle_kernels_have_the_bits_of_the_whole_array_formulas(small_blocks):
    for p, t in (random_cells(3), icosphere(10, 2)):
        P = p[t]
        assert np.array_equal(topology.triangle_areas(p, t),
                              0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1))
        triple = np.einsum("ij,ij->i", P[:, 0], np.cross(P[:, 1], P[:, 2]))
        assert topology.signed_volume(p, t) == float(triple.sum() / 6.0)
        lab = np.arange(len(t)) % 3
        assert np.array_equal(topology.component_signed_volumes(p, t, lab, 3),
                              np.bincount(lab, weights=triple / 6.0, minlength=3))
        assert np.array_equal(quality.triangle_quality(p, t), ref_triangle_quality(p, t))
        assert np.array_equal(quality.edge_lengths(p, t), ref_edge_lengths(p, t))


def test_kernels_on_no_cells():
    p = np.zeros((3, 3))
    for k in (3, 4):
        assert quality.edge_lengths(p, np.zeros((0, k), np.int64)).shape == (0,)
    assert topology.tet_volumes(p, np.zeros((0, 4), np.int64)).shape == (0,)
    assert topology.triangle_areas(p, np.zeros((0, 3), np.int64)).shape == (0,)
    assert all(len(a) == 0 for a in cells._tet_face_groups(np.zeros((0, 4), np.int64)))


def test_face_groups_are_those_of_the_triangle_keys(small_blocks):
    _, t = random_cells(4, 400, 30)
    key = np.sort(np.concatenate([cells.tri_keys(t[:, i], t[:, j], t[:, k]) for i, j, k in cells.TET_FACES]))
    u, c = np.unique(key, return_counts=True)
    got = cells._tet_face_groups(t.astype(np.int32))
    assert np.array_equal(got[0], u) and np.array_equal(got[1], c)


# ----------------------------------------------------------------- the summary


def test_sums_by_tag_are_the_masked_sums():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(1, 3000))
        v = rng.random(n) * 10.0 ** rng.integers(-3, 4, n)
        v[rng.random(n) < 0.05] = np.nan
        tags = rng.integers(0, 5, n)
        u, c = np.unique(tags, return_counts=True)
        assert _sums_by_tag(v, tags, u, c, nan=True) == [float(np.nansum(v[tags == t])) for t in u]
        w = np.nan_to_num(v)
        assert _sums_by_tag(w, tags, u, c) == [float(w[tags == t].sum()) for t in u]


def test_describe_tets(small_blocks):
    m = cube_tets()
    d = describe(m)
    vol = ref_tet_volumes(m.points, m.cells)
    assert d["volume"] == float(np.abs(vol).sum())
    assert [r["volume"] for r in d["volume_tags"]] == [float(np.abs(vol[m.volume_tags == t]).sum()) for t in (1, 2)]
    assert sum(r["cells"] for r in d["volume_tags"]) == m.n_cells
    fa = topology.triangle_areas(m.points, m.faces)
    assert [r["area"] for r in d["tags"]] == [float(fa[m.face_tags == t].sum()) for t in (10, 11, 12)]
    assert d["topology"] == {"boundary_faces_of_tets": m.n_faces, "nonconforming_faces": 0}
    assert d["quality"]["tetra"]["min"] == float(ref_tet_quality(m.points, m.cells).min())
    assert d["quality"]["edge_length"]["mean"] == float(ref_edge_lengths(m.points, m.cells).mean())
    assert d["defects"] == [] and d["rings"] == [] and d["self_intersections"] is None
    assert list(d)[:8] == ["kind", "points", "bounds", "diagonal", "tags_array", "unit_hint", "cells", "volume"]


def test_describe_tets_reports_the_defects():
    m = cube_tets(3)
    bad = VolumeMesh(m.points, np.concatenate([m.cells[:1, [0, 2, 1, 3]], m.cells, m.cells[5:6, ::-1]]), "tetra")
    d = describe(bad)
    text = " | ".join(d["defects"])
    assert "inverted" in text and "duplicate volume cells" in text and "non-conforming" in text
    assert d["topology"]["nonconforming_faces"] > 0


def test_describe_surface_with_coincident_vertices():
    p, t = icosphere(10, 2)
    s = Surface(p, t, np.where(np.arange(len(t)) % 2, 1, 2))
    d = describe(s)
    assert d["defects"] == [] and d["self_intersections"] == 0 and d["topology"]["closed"]
    # a vertex duplicated under a new id: reported, and it does not make crossings
    p2 = np.vstack([p, p[t[0, 0]]])
    t2 = t.copy()
    t2[0, 0] = len(p)
    d2 = describe(Surface(p2, t2))
    assert any("coincident vertices" in x for x in d2["defects"]) and d2["self_intersections"] == 0


def test_describe_outward_follows_the_nesting_rule():
    """A wall as two nested closed surfaces (the inner one facing into the cavity,
    negative volume) is outward, as ``check`` says; the same wall with its outer
    surface flipped, or with both facing out, is not; open surfaces get None."""
    from cardiomesh_cli.validate import failures

    p, t = icosphere(10, 2)
    inner = Surface(np.vstack([p, 0.5 * p]), np.vstack([t, t[:, ::-1] + len(p)]))
    assert describe(inner)["topology"]["outward"] is True and failures(inner, ["outward"]) == []
    both_out = Surface(inner.points, np.vstack([t, t + len(p)]))
    assert describe(both_out)["topology"]["outward"] is False and failures(both_out, ["outward"])
    flipped = Surface(inner.points, np.vstack([t[:, ::-1], t + len(p)]))
    assert describe(flipped)["topology"]["outward"] is False
    assert describe(Surface(p, t))["topology"]["outward"] is True
    assert describe(Surface(p, t[1:]))["topology"]["outward"] is None


def test_info_plugin_prints_what_the_core_computes():
    from cardiomesh_cli.summary import describe as core_describe
    from cardiomesh_plugins import info

    assert info.plugin.resolve_function() is core_describe
    assert len(Path(info.__file__).read_text().splitlines()) < 200
