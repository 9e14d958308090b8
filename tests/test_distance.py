"""Distances to surfaces, polylines and rings: analytic checks, brute-force checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cardiomesh_cli.kernels.distance import (_segment_distance, point_polyline_distance, point_ring_distance, point_surface_distance, ring_segments)
from cardiomesh_cli.kernels.polylines import read_polylines, write_polylines


def icosphere(radius=10.0, subdiv=3):
    import pyvista as pv

    s = pv.Icosphere(radius=radius, nsub=subdiv)
    return np.asarray(s.points, float), s.faces.reshape(-1, 4)[:, 1:].astype(np.int64)


def test_surface_distance_sign_and_value():
    V, F = icosphere(10.0, 4)
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = np.where(np.arange(500) % 2 == 0, 14.0, 5.0)
    P = dirs * r[:, None]
    d, c, f = point_surface_distance(P, V, F, signed=True)
    assert np.all(d[::2] > 0) and np.all(d[1::2] < 0)          # outside positive, inside negative
    # inscribed polyhedron: distances within the sagitta of the exact sphere values
    sag = 10.0 * (1 - np.cos(np.deg2rad(4)))
    assert np.allclose(np.abs(d), np.abs(r - 10.0), atol=sag + 0.05)
    # closest points lie on the returned faces
    p = V[F[f]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.allclose(np.einsum("ij,ij->i", c - p[:, 0], n) / np.linalg.norm(n, axis=1), 0, atol=1e-9)
    assert np.allclose(np.linalg.norm(P - c, axis=1), np.abs(d), atol=1e-9)
    du, _, _ = point_surface_distance(P, V, F, signed=False)
    assert np.all(du >= 0) and np.allclose(du, np.abs(d))


def test_surface_distance_parallel_matches_serial(monkeypatch):
    import cardiomesh_cli.kernels.distance as dist
    from cardiomesh_cli.kernels import parallel

    V, F = icosphere(10.0, 3)
    P = np.random.default_rng(2).uniform(-15, 15, (3000, 3))
    monkeypatch.setattr(dist, "PARALLEL_MIN_QUERIES", 100)
    d2, c2, f2 = dist.point_surface_distance(P, V, F, signed=True, workers=2)
    assert parallel.LAST_FAILED_SHARES == 0                  # the child really computed its share
    d1, c1, f1 = dist.point_surface_distance(P, V, F, signed=True, workers=1)
    assert np.array_equal(d1, d2) and np.array_equal(c1, c2) and np.array_equal(f1, f2)
    # the polyline queries take the same forked path
    seg = F[:, :2]
    a = dist.point_polyline_distance(P, V, seg, workers=3, return_index=True)
    assert parallel.LAST_FAILED_SHARES == 0
    b = dist.point_polyline_distance(P, V, seg, workers=1, return_index=True)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_forked_fill_recomputes_a_failed_share():
    """A child that dies leaves its share to the parent: the result is complete."""
    import os

    import cardiomesh_cli.kernels.parallel as dist

    parent = os.getpid()

    def run(share, out):
        lo, hi = share
        if lo == 50 and os.getpid() != parent:
            raise RuntimeError("child fails")
        out[lo:hi, 0] = np.arange(lo, hi)

    got = dist.forked_fill(100, 1, [(0, 50), (50, 100)], run)
    assert np.array_equal(got[:, 0], np.arange(100))
    assert dist.LAST_FAILED_SHARES == 1


def test_ring_distance_circle():
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    R = np.c_[20 * np.cos(th), 20 * np.sin(th), 0 * th]
    Q = np.random.default_rng(3).uniform(-60, 60, (20000, 3))
    d, c = point_ring_distance(Q, R)
    rho = np.hypot(Q[:, 0], Q[:, 1])
    sag = 20 * (1 - np.cos(np.pi / 400))
    assert np.abs(d - np.hypot(rho - 20, Q[:, 2])).max() <= sag + 1e-9
    assert np.allclose(np.linalg.norm(Q - c, axis=1), d)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 300))
def test_polyline_distance_equals_brute_force(seed, nseg):
    rng = np.random.default_rng(seed)
    X = np.cumsum(rng.normal(size=(nseg + 1, 3)) * rng.uniform(0.1, 3, (nseg + 1, 1)), axis=0)
    seg = np.stack([np.arange(nseg), np.arange(1, nseg + 1)], 1)
    Q = rng.uniform(X.min(0) - 10, X.max(0) + 10, (300, 3))
    d, c = point_polyline_distance(Q, X, seg)
    dd, _ = _segment_distance(Q[:, None], X[seg[:, 0]][None], X[seg[:, 1]][None])
    assert np.allclose(d, np.sqrt(dd.min(1)), atol=1e-12)


def test_polyline_roundtrip(tmp_path):
    loops = [np.random.default_rng(0).normal(size=(7, 3)), np.random.default_rng(1).normal(size=(5, 3))]
    p = write_polylines(tmp_path / "r.vtp", loops, {"ring": [1, 2], "label": ["R1", "R2"]})
    pts, segs, cd = read_polylines(p)
    assert len(segs) == 7 + 5
    assert np.array_equal(cd["ring"], np.r_[np.full(7, 1), np.full(5, 2)])
    d, _ = point_polyline_distance(loops[0], pts, segs)
    assert np.allclose(d, 0)


def test_ring_segments_closed():
    s = ring_segments(4)
    assert s.tolist() == [[0, 1], [1, 2], [2, 3], [3, 0]]
