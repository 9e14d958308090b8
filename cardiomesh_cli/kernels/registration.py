"""Rigid registration of point sets (boundary rings) with Open3D.

* :func:`center_alignment`: the translation that moves the source centroid
  onto the target centroid (the paper's "geometric centres").
* :func:`icp`: point-to-point ICP (Open3D) from an initial transform.
* :func:`global_registration`: FPFH features + RANSAC (Open3D, fixed seed)
  for an unknown orientation.  A ring is a curve, on which FPFH features are
  weak, so the RANSAC guess competes with the candidate frames of the rings'
  principal axes (all right-handed sign choices, both traversal senses); each
  candidate is refined by ICP and the one with the smallest mean distance wins.
* :func:`register`: ``none`` | ``centers`` | ``icp`` (centres, then ICP), with
  ``global_=True`` adding the global step before ICP.

Every function returns a 4×4 homogeneous matrix; results are deterministic.
Open3D is imported inside the functions (its import costs ~1 s).
"""

from __future__ import annotations

import numpy as np

SEED = 0


def apply_transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    P = np.asarray(points, np.float64).reshape(-1, 3)
    return P @ T[:3, :3].T + T[:3, 3]


def center_alignment(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(target, np.float64).mean(0) - np.asarray(source, np.float64).mean(0)
    return T


def _open3d():
    """open3d, with its C++ log (``[Open3D WARNING] Too few correspondences`` ...) at the
    level of cardiomesh's console: errors only under --quiet, warnings otherwise."""
    import open3d as o3d

    from .. import console

    level = o3d.utility.VerbosityLevel
    o3d.utility.set_verbosity_level(level.Error if console.is_quiet() else
                                    level.Debug if console.is_debug() else level.Warning)
    return o3d


def _cloud(points, normals=None):
    o3d = _open3d()

    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points, np.float64))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, np.float64))
    return pc


def _scale(points: np.ndarray) -> float:
    P = np.asarray(points, np.float64)
    return float(np.linalg.norm(P.max(0) - P.min(0))) or 1.0


def icp(source: np.ndarray, target: np.ndarray, init: np.ndarray | None = None,
        max_distance: float | None = None, iterations: int = 200) -> np.ndarray:
    """Point-to-point ICP of ``source`` onto ``target`` (Open3D)."""
    o3d = _open3d()

    init = np.eye(4) if init is None else np.asarray(init, np.float64)
    if max_distance is None:
        max_distance = 0.5 * max(_scale(source), _scale(target))
    reg = o3d.pipelines.registration
    res = reg.registration_icp(_cloud(source), _cloud(target), float(max_distance), init,
                               reg.TransformationEstimationPointToPoint(),
                               reg.ICPConvergenceCriteria(relative_fitness=1e-10, relative_rmse=1e-10,
                                                          max_iteration=int(iterations)))
    return np.asarray(res.transformation, np.float64)


def _densify(ring: np.ndarray, n: int = 256) -> np.ndarray:
    """Points evenly spaced along a closed polyline."""
    R = np.asarray(ring, np.float64)
    seg = np.roll(R, -1, 0) - R
    L = np.linalg.norm(seg, axis=1)
    s = np.concatenate([[0], np.cumsum(L)])
    t = np.linspace(0, s[-1], n, endpoint=False)
    i = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(R) - 1)
    w = ((t - s[i]) / np.where(L[i] > 0, L[i], 1.0))[:, None]
    return R[i] + w * seg[i]


def _frame(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = P.mean(0)
    _, _, vt = np.linalg.svd(P - c, full_matrices=False)
    R = vt.T
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1
    return c, R


def _mean_distance(src: np.ndarray, tgt: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    return float(cKDTree(tgt).query(src)[0].mean())


def _ransac(src: np.ndarray, tgt: np.ndarray, voxel: float) -> np.ndarray:
    o3d = _open3d()

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(SEED)
    feats = []
    clouds = []
    for P in (src, tgt):
        pc = _cloud(P)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        pc.orient_normals_towards_camera_location(P.mean(0) + np.array([0.0, 0.0, 1e6]))
        f = reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        feats.append(f)
        clouds.append(pc)
    res = reg.registration_ransac_based_on_feature_matching(
        clouds[0], clouds[1], feats[0], feats[1], True, 1.5 * voxel,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
        reg.RANSACConvergenceCriteria(100000, 0.999))
    return np.asarray(res.transformation, np.float64)


def global_registration(source: np.ndarray, target: np.ndarray, accept=None) -> np.ndarray:
    """A rigid transform for an unknown orientation (then refined by :func:`icp`).

    ``accept(T) -> bool`` filters the candidates (e.g. the template must land on
    the far side of the reference ring); the best accepted one wins, or the best
    of all when none is accepted."""
    src = _densify(source)
    tgt = _densify(target)
    scale = max(_scale(src), _scale(tgt))
    cs, Rs = _frame(src)
    ct, Rt = _frame(tgt)
    cands = []
    for sx in (1, -1):        # right-handed sign choices of the principal axes
        for sy in (1, -1):
            D = np.diag([sx, sy, sx * sy])
            R = Rt @ D @ Rs.T
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = ct - R @ cs
            cands.append(T)
    try:
        cands.append(_ransac(src, tgt, scale / 40.0))
    except (RuntimeError, ValueError) as exc:  # open3d's failures; the frame candidates remain
        from .. import console

        console.warn(f"global registration: RANSAC failed ({exc}); using the principal-axes candidates only")
    scored = []
    for k, T in enumerate(cands):  # a handful of candidates
        T2 = icp(src, tgt, T, max_distance=0.25 * scale)
        scored.append((round(_mean_distance(apply_transform(src, T2), tgt) / scale, 9), k, T2))
    scored.sort(key=lambda x: (x[0], x[1]))
    if accept is not None:
        for _, _, T2 in scored:
            if accept(T2):
                return T2
    return scored[0][2]


def register(source: np.ndarray, target: np.ndarray, method: str = "icp", global_: bool = False,
             accept=None) -> np.ndarray:
    """Rigid transform taking ``source`` onto ``target``: method none | centers | icp.

    ``accept``: candidate filter of the global step (see :func:`global_registration`)."""
    method = method.lower()
    if method == "none":
        return np.eye(4)
    if method in ("centers", "centres", "center"):
        return center_alignment(source, target)
    if method != "icp":
        raise ValueError(f"unknown registration {method!r} (none, centers, icp)")
    if global_:
        T0 = global_registration(source, target, accept)
    else:
        T0 = center_alignment(source, target)
    # final ICP: the source vertices onto a dense sampling of the target curve
    src = np.asarray(source, np.float64)
    tgt = _densify(target, max(4096, 16 * len(target)))
    return icp(src, tgt, T0, max_distance=0.5 * max(_scale(src), _scale(tgt)))


__all__ = ["apply_transform", "center_alignment", "icp", "global_registration", "register"]
