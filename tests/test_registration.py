"""Rigid registration of rings (Open3D): centres, ICP, global + ICP; deterministic."""

import numpy as np

from cardiomesh_cli.kernels.registration import apply_transform, register


def _ring(n=60):
    t = 2 * np.pi * np.arange(n) / n
    # asymmetric, non-planar loop: its orientation is recoverable
    return np.c_[10 * np.cos(t), 6 * np.sin(t) + 1.5 * np.cos(2 * t), 2.0 * np.sin(3 * t) + np.cos(t)]


def _rot(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _moved(P, R, t):
    return P @ R.T + t


def test_centers_is_a_translation():
    src = _ring()
    tgt = src + [5, -2, 7]
    T = register(src, tgt, "centers")
    assert np.allclose(T[:3, :3], np.eye(3))
    assert np.allclose(apply_transform(src, T), tgt)


def test_icp_recovers_a_small_rotation():
    src = _ring()
    R, t = _rot([1, 2, 3], 12), np.array([3.0, 1.0, -2.0])
    tgt = _moved(src, R, t)
    T = register(src, tgt, "icp")
    assert np.abs(apply_transform(src, T) - tgt).max() < 1e-4 * 20  # 1e-4 of the ring size


def test_global_then_icp_recovers_a_large_rotation_deterministically():
    src = _ring()
    R, t = _rot([0.3, -1, 0.5], 130), np.array([40.0, -10.0, 5.0])
    tgt = _moved(src, R, t)[::-1]  # other traversal sense and start do not matter
    T1 = register(src, tgt, "icp", global_=True)
    T2 = register(src, tgt, "icp", global_=True)
    assert np.array_equal(T1, T2)
    assert np.abs(apply_transform(src, T1) - _moved(src, R, t)).max() < 1e-4 * 20
    # a plain ICP from the centres does not find it (why --global exists)
    T3 = register(src, tgt, "icp")
    assert np.abs(apply_transform(src, T3) - _moved(src, R, t)).max() > 1.0
