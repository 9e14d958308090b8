"""The shortcuts of the surface commands' reading, checks and writing (issue io) against
what they replace, on random small surfaces (hypothesis, derandomized by the conftest
profile):

* the grouped self-intersection test's subset by vertex flags (groups 1, 2 and 3:
  connect surfaces' band between two inputs) = the subset by the triangles' boxes, and
  the grouped test = the whole test's pairs that the groups ask about;
* the VTK XML writer's reuse of the compressed blocks it read: the same file bytes as
  compressing afresh, the same arrays read back, and no reuse of blocks another
  compressor (or level) made;
* ``SurfaceFacts.watertight`` and every check's messages the same whichever way the
  open-surface guess sends it (the edge table first, or the watertight sort);
* ``edge_info`` by packed bit fields = by keys min·n + max (every field equal);
* connect surfaces' output facts seeded from its inputs' (areas, watertight) = computed
  afresh on the output, closed or open, with surface 2 flipped or not;
* connect surfaces' band walk and start pair in Python floats / axis by axis = the
  numpy arithmetic they replace, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_near_changed_is_boxes_asked, icosphere, watertight_by_edges
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def crossing_spheres(draw):
    """Two to four spheres, side by side or crossing, with a random group (1, 2, 3) per
    triangle: by sphere (two inputs and a changed part), or at random."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    k = draw(st.integers(2, 4))
    P, T, G = [], [], []
    off = 0
    for s in range(k):
        p, t = icosphere(float(rng.uniform(0.5, 2.5)), int(rng.integers(1, 3)))
        P.append(p + rng.uniform(-3.0, 3.0, 3))
        T.append(t + off)
        G.append(np.full(len(t), 1 + s % 2, np.uint8))
        off += len(p)
    P, T, G = np.vstack(P), np.vstack(T).astype(np.int64), np.concatenate(G)
    layout = draw(st.sampled_from(["by-sphere", "random", "no-2", "no-3"]))
    frac = draw(st.floats(0.0, 0.5))
    if layout == "random":
        G = rng.choice(np.array([1, 2, 3], np.uint8), len(T))
    elif layout == "no-2":
        G = np.where(rng.random(len(T)) < frac, 3, 1).astype(np.uint8)
    if layout != "no-3":
        G[rng.random(len(T)) < frac] = 3
        G[int(rng.integers(len(T)))] = 3
    if draw(st.booleans()):   # points no triangle uses, beyond the others
        P = np.vstack([P, rng.uniform(-20, 20, (5, 3))])
    return P, T, G


@PROPERTY
@given(crossing_spheres())
def test_near_changed_is_boxes_asked_with_two_inputs(case):
    P, T, G = case
    assert_near_changed_is_boxes_asked(P, T, G)


@PROPERTY
@given(crossing_spheres())
def test_grouped_pairs_are_the_asked_pairs_of_the_whole_test(case):
    from cardiomesh_cli.kernels.intersect import self_intersecting_pairs

    P, T, G = case
    whole = self_intersecting_pairs(P, T)
    asked = whole[(G[whole[:, 0]] | G[whole[:, 1]]) == 3] if len(whole) else whole
    got = self_intersecting_pairs(P, T, groups=G)
    assert np.array_equal(got.reshape(-1, 2), asked.reshape(-1, 2))


def _big_surface(n: int = 40_000, seed: int = 0):
    from cardiomesh_cli.mesh import Surface

    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 3)).round(3)            # rounded: the blocks compress (level 1)
    T = rng.integers(0, n, (2 * n, 3))
    return Surface(P, T, rng.integers(1, 4, 2 * n).astype(np.int32), {"f": np.arange(n) * 0.5})


def _fresh_bytes(s, path):
    """The file ``s`` gives with nothing read before (every block compressed here)."""
    from cardiomesh_cli.io import vtkxml, write_mesh

    kept = list(vtkxml._READ_BLOCKS)
    vtkxml._READ_BLOCKS[:] = []
    try:
        write_mesh(s, path, provenance=None)
    finally:
        vtkxml._READ_BLOCKS[:] = kept
    return path.read_bytes()


@pytest.mark.parametrize("change", ["none", "tags", "middle", "append", "prefix"])
def test_reused_blocks_give_the_fresh_bytes(tmp_path, change):
    """Read a file, change the mesh as the commands do (retag, move a point, append
    points and triangles, keep a prefix), write it: the bytes of a fresh compression,
    with the blocks that did not change taken from the file read."""
    from cardiomesh_cli.io import read_mesh, vtkxml, write_mesh
    from cardiomesh_cli.mesh import Surface

    src = tmp_path / "in.vtp"
    s0 = _big_surface()
    write_mesh(s0, src, provenance=None)
    vtkxml._READ_BLOCKS[:] = []
    s = read_mesh(src)
    assert len(vtkxml._READ_BLOCKS) >= 3                 # points, connectivity, offsets, f
    P, T, tags = s.points.copy(), s.triangles.copy(), s.tags.copy()
    if change == "tags":
        tags = np.where(tags == 1, 7, tags).astype(np.int32)
    elif change == "middle":
        P[len(P) // 2] += 0.25
    elif change == "append":
        P = np.vstack([P, P[:10] + 0.5])
        T = np.vstack([T, T[:10] + 5])
        tags = np.r_[tags, tags[:10]]
    elif change == "prefix":
        T, tags = T[:60_000], tags[:60_000]             # the first triangles (their blocks)
    out = Surface(P, T, tags, {"f": np.zeros(len(P)) if change == "append" else s.point_data["f"][:len(P)]})
    calls = []
    real = vtkxml.zlib.compress
    try:
        vtkxml.zlib.compress = lambda b, level: calls.append(len(b)) or real(b, level)
        write_mesh(out, tmp_path / "reused.vtp", provenance=None)
    finally:
        vtkxml.zlib.compress = real
    got = (tmp_path / "reused.vtp").read_bytes()
    assert got == _fresh_bytes(out, tmp_path / "fresh.vtp")
    back = read_mesh(tmp_path / "reused.vtp")
    assert np.array_equal(back.points, P) and np.array_equal(back.triangles, T) and np.array_equal(back.tags, tags)
    total = sum(-(-x.nbytes // vtkxml.BLOCK) for x in (P, T.astype(np.int32), tags))
    assert len(calls) < total / 2                        # most blocks reused, not compressed


def test_blocks_of_another_level_are_not_reused(tmp_path, monkeypatch):
    """A file compressed at another level (another writer): its blocks are not reused,
    the output has the bytes this writer makes."""
    from cardiomesh_cli.io import read_mesh, vtkxml, write_mesh

    src = tmp_path / "in.vtp"
    s0 = _big_surface(seed=1)
    with monkeypatch.context() as m:
        m.setattr(vtkxml, "LEVEL", 6)
        write_mesh(s0, src, provenance=None)
    vtkxml._READ_BLOCKS[:] = []
    s = read_mesh(src)
    assert vtkxml._READ_BLOCKS
    write_mesh(s, tmp_path / "out.vtp", provenance=None)
    assert (tmp_path / "out.vtp").read_bytes() == _fresh_bytes(s, tmp_path / "fresh.vtp")
    assert (tmp_path / "out.vtp").read_bytes() != src.read_bytes()


def test_read_blocks_are_bounded(monkeypatch):
    from cardiomesh_cli.io import vtkxml

    monkeypatch.setattr(vtkxml, "_READ_BLOCKS", [])
    monkeypatch.setattr(vtkxml, "READ_BLOCKS_BYTES", 3 * vtkxml.BLOCK)
    for k in range(5):
        vtkxml._remember(bytes([k]) * 2 * vtkxml.BLOCK, [b"x", b"y"], vtkxml.BLOCK)
    assert len(vtkxml._READ_BLOCKS) == 1 and vtkxml._READ_BLOCKS[0][0][:1] == bytes([4])


def _connect_rings_numpy(p1, p2, reverse2):
    """The band walk as it was written with numpy scalars (the reference)."""
    from cardiomesh_cli.algorithms.surface_connection import _start

    n1, n2 = len(p1), len(p2)
    s1, s2 = _start(p1, p2)
    step2 = -1 if reverse2 else 1
    tris = np.empty((n1 + n2, 3), np.int64)
    i1, i2, c1, c2 = s1, s2, 0, 0
    for k in range(n1 + n2):
        j1, j2 = (i1 + 1) % n1, (i2 + step2) % n2
        if c1 == n1:
            take1 = False
        elif c2 == n2:
            take1 = True
        else:
            take1 = bool(np.sum((p1[j1] - p2[i2]) ** 2) < np.sum((p2[j2] - p1[i1]) ** 2))
        if take1:
            tris[k] = (i1, n1 + i2, j1)
            i1, c1 = j1, c1 + 1
        else:
            tris[k] = (i1, n1 + i2, n1 + j2)
            i2, c2 = j2, c2 + 1
    return tris


@PROPERTY
@given(st.integers(0, 2**31 - 1), st.integers(3, 300), st.integers(3, 300), st.booleans(), st.booleans())
def test_band_walk_is_the_numpy_walk(seed, n1, n2, reverse2, grid):
    from cardiomesh_cli.algorithms import surface_connection as C

    rng = np.random.default_rng(seed)
    t1, t2 = np.sort(rng.random(n1)) * 2 * np.pi, np.sort(rng.random(n2)) * 2 * np.pi
    p1 = np.c_[np.cos(t1), np.sin(t1), 0.1 * rng.normal(size=n1)] * rng.uniform(0.5, 30)
    p2 = np.c_[np.cos(t2), np.sin(t2), 1 + 0.1 * rng.normal(size=n2)] * rng.uniform(0.5, 30)
    if grid:   # coordinates on a grid: ties between the two candidate edges
        p1, p2 = np.round(p1 * 4) / 4, np.round(p2 * 4) / 4
    d_ref = ((p1[:, None, :] - p2[None, :, :]) ** 2).sum(-1)
    i = int(np.argmin(d_ref.min(1)))
    assert C._start(p1, p2) == (i, int(np.argmin(d_ref[i])))
    assert np.array_equal(C.connect_rings(p1, p2, reverse2), _connect_rings_numpy(p1, p2, reverse2))


@PROPERTY
@given(crossing_spheres(), st.sampled_from(["closed", "holes", "flip", "unused"]))
def test_open_guess_changes_no_answer(case, damage):
    from cardiomesh_cli import validate
    from cardiomesh_cli.mesh import Surface

    P, T, _ = case
    rng = np.random.default_rng(len(T))
    if damage == "holes":
        T = T[rng.random(len(T)) > 0.05]
    elif damage == "flip":
        T = T.copy()
        T[0] = T[0, ::-1]
    elif damage == "unused":
        P = np.vstack([P, rng.normal(size=(200, 3))])
    reqs = ("finite", "no_degenerate", "manifold", "oriented", "closed", "outward")
    got = []
    for limit in (-1e18, 1e18):          # guessed open always / never
        validate.LIKELY_OPEN = limit
        try:
            f = validate.SurfaceFacts(Surface(P, T))
            got.append((f.watertight, validate.surface_failures(f.s, reqs, f)))
        finally:
            validate.LIKELY_OPEN = 64
    assert got[0] == got[1]
    assert got[0][0] == watertight_by_edges(T)


@PROPERTY
@given(crossing_spheres(), st.sampled_from(["none", "holes", "flip", "dup", "repeat", "sparse", "nonmanifold"]))
def test_packed_edge_table_is_the_divmod_one(case, damage):
    from cardiomesh_cli.kernels import topology

    P, T, _ = case
    rng = np.random.default_rng(len(T) + 7)
    T = T.copy()
    if damage == "holes":
        T = T[rng.random(len(T)) > 0.1]
    elif damage == "flip":
        T[:7] = T[:7, ::-1]
    elif damage == "dup":
        T = np.vstack([T, T[:5], T[3:9, ::-1]])
    elif damage == "repeat":
        T[:4, 1] = T[:4, 0]                       # half-edges (v, v)
    elif damage == "sparse":
        T = T * 1000 + 3                          # large, sparse ids
    elif damage == "nonmanifold":
        T = np.vstack([T, np.c_[T[:6, :2], T[6:12, 2]]])
    lazy = topology.edge_info(T)             # the boundary half-edges before halfedge_edge is built
    bhe_lazy = topology.boundary_halfedges(T, lazy)
    assert lazy._halfedge_edge is None
    got = topology.edge_info(T)
    want = topology._edge_info_divmod(T.astype(np.int64), int(T.max()) + 1)
    for f in ("edges", "counts", "inconsistent", "halfedge_edge"):
        assert np.array_equal(getattr(got, f), getattr(want, f)), f
        assert getattr(got, f).dtype == getattr(want, f).dtype, f
    # the boundary half-edges gathered alone = the rows of the whole half-edge table
    bhe = topology.boundary_halfedges(T, got)
    assert np.array_equal(bhe, topology.halfedges(T.astype(np.int64))[got.counts[got.halfedge_edge] == 1])
    assert np.array_equal(bhe_lazy, bhe)


def _tube(n_around, n_along, z0, z1, r, rng):
    t = 2 * np.pi * (np.arange(n_around) + rng.uniform(0, 1)) / n_around
    z = np.linspace(z0, z1, n_along)
    P = np.array([[r * np.cos(a), r * np.sin(a), zz] for zz in z for a in t])
    P[:, :2] *= 1 + 0.05 * rng.uniform(-1, 1, (len(P), 1))
    tris = []
    for i in range(n_along - 1):
        for j in range(n_around):
            a, b = i * n_around + j, i * n_around + (j + 1) % n_around
            tris += [(a, b, b + n_around), (a, b + n_around, a + n_around)]
    return np.array(P), np.array(tris)


def _capped(P, T, top: bool):
    """Close the ring at the top (or bottom) of a tube by a fan."""
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.mesh import Surface

    s = Surface(P, T)
    ring = (max if top else min)(extract_rings(s), key=lambda r: r.centroid[2])
    v = ring.vertices
    fan = np.c_[v[1:].tolist() + [v[0]], v, np.full(len(v), len(P))]
    return np.vstack([P, ring.points.mean(0)]), np.vstack([T, fan])


@PROPERTY
@given(st.integers(0, 2**31 - 1), st.booleans(), st.booleans(), st.booleans())
def test_connected_surface_facts_from_the_inputs(seed, closed, flip, hole):
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.validate import SurfaceFacts, surface_failures

    rng = np.random.default_rng(seed)
    P1, T1 = _tube(int(rng.integers(8, 30)), 4, 0.0, 1.0, 1.0, rng)
    P2, T2 = _tube(int(rng.integers(8, 30)), 4, 1.5, 3.0, float(rng.uniform(0.8, 1.3)), rng)
    if closed:
        P1, T1 = _capped(P1, T1, top=False)
        P2, T2 = _capped(P2, T2, top=True)
    if hole:
        T2 = np.delete(T2, len(T2) // 2, axis=0)
    if flip:
        T2 = T2[:, [0, 2, 1]]
    s1, s2 = Surface(P1, T1), Surface(P2, T2)
    reqs = ("finite", "no_degenerate", "manifold", "oriented")
    for s in (s1, s2):   # the input checks, as load_surface makes them (edges, areas)
        assert surface_failures(s, reqs) == []
    out, r1, r2 = connect_surfaces(s1, s2, "auto" if closed else "near:0,0,1", "auto" if closed else "near:0,0,1.5")
    seeded = SurfaceFacts.of(out)._cache
    fresh = SurfaceFacts(Surface(out.points.copy(), out.triangles.copy()))
    assert "areas" in seeded and np.array_equal(seeded["areas"], fresh.triangle_areas)
    assert "watertight" in seeded
    assert seeded["watertight"] == watertight_by_edges(out.triangles)
    assert seeded["watertight"] == (closed and not hole)
