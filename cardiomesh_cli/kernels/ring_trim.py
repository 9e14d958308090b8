"""Regularising a jagged boundary ring by an exact level-set cut of its surface.

A segmentation gives an open surface whose rings are voxel staircases: the rim
goes up and down across the ring's mean plane by about a voxel (and crosses the
staircase steps of the wall).  A band built between such a ring and another one
(the surface connection, §2.1.1) inherits the zigzag and folds over itself or the
rim of the surface.  This kernel replaces the jagged rim by a smooth one *within
the surface*:

1. the ring's mean plane (centroid ``c``, Newell normal), oriented so that ``u``
   points out of the surface across the ring (away from the ring's neighbours);
2. the height of the rim over the plane as a function of the polar angle θ round
   ``c`` is fitted by a short Fourier series ``F(θ)`` (``harmonics`` terms: 1 is
   a tilted plane, 2 a saddle as a mitral annulus has), by least squares;
3. ``g(q) = (q − c)·u − F(θ(q))`` on the surface points: its residual on the
   ring is the jaggedness (max − min), and the cut level is its minimum on the
   ring, so the whole jagged rim lies at or above it;
4. the surface near the ring is cut exactly on ``g = level``
   (:func:`cardiomesh_cli.kernels.levelset.cut_surface_full`) and the side above
   is removed: the new ring is a level curve of a smooth function, i.e. the rim
   follows the smooth fitted curve, at most the jaggedness inside the old one.

A ring whose jaggedness is below ``tolerance`` × its median edge length (any
clean, smooth ring: the fit is then exact up to round-off or the curve's higher
harmonics) is left alone, so surfaces that are not segmentation-like come out
bit-identical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import Surface

#: Fourier terms of the fitted rim height (2: plane tilt and saddle)
DEFAULT_HARMONICS = 2
#: a ring is jagged when its residual spread exceeds this × its median edge
DEFAULT_TOLERANCE = 0.2
#: the cut's snap (fraction of an edge): no slivers narrower than this
TRIM_SNAP = 0.15


@dataclass
class RingFit:
    centre: np.ndarray
    up: np.ndarray          # unit: out of the surface across the ring
    e1: np.ndarray
    e2: np.ndarray
    coeffs: np.ndarray      # a0, a1, b1, a2, b2, ...
    residual: np.ndarray    # g on the ring points
    median_edge: float

    @property
    def jaggedness(self) -> float:
        return float(self.residual.max() - self.residual.min()) if len(self.residual) else 0.0

    def height(self, q: np.ndarray) -> np.ndarray:
        """g(q) for points ``q`` (n, 3)."""
        d = q - self.centre
        th = np.arctan2(d @ self.e2, d @ self.e1)
        return d @ self.up - _basis(th, (len(self.coeffs) - 1) // 2) @ self.coeffs


def _basis(theta: np.ndarray, k: int) -> np.ndarray:
    cols = [np.ones_like(theta)]
    for j in range(1, k + 1):
        cols += [np.cos(j * theta), np.sin(j * theta)]
    return np.stack(cols, 1)


def fit_ring(s: Surface, ring_vertices, harmonics: int = DEFAULT_HARMONICS) -> RingFit:
    """The smooth curve fitted to a boundary ring of ``s`` (see the module docstring)."""
    from .topology import edge_info

    v = np.asarray(ring_vertices, np.int64)
    p = s.points[v]
    c = p.mean(0)
    n = np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(0)
    nn = np.linalg.norm(n)
    n = n / nn if nn > 0 else np.array([0.0, 0.0, 1.0])
    # the surface's side: its vertices next to the ring (not on it) lie below the rim
    e = edge_info(s.triangles).edges
    on = np.zeros(s.n_points, bool)
    on[v] = True
    nb = np.concatenate([e[on[e[:, 0]] & ~on[e[:, 1]], 1], e[on[e[:, 1]] & ~on[e[:, 0]], 0]])
    if len(nb) and float(np.mean((s.points[nb] - c) @ n)) > 0:
        n = -n
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 = a / np.linalg.norm(a)
    e2 = np.cross(n, e1)
    d = p - c
    th = np.arctan2(d @ e2, d @ e1)
    k = max(0, min(int(harmonics), (len(v) - 1) // 4))
    B = _basis(th, k)
    coeffs = np.linalg.lstsq(B, d @ n, rcond=None)[0]
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    fit = RingFit(c, n, e1, e2, coeffs, np.zeros(0), float(np.median(seg)) if len(seg) else 0.0)
    fit.residual = fit.height(p)
    return fit


def is_jagged(fit: RingFit, tolerance: float = DEFAULT_TOLERANCE) -> bool:
    return fit.jaggedness > tolerance * fit.median_edge


def trim_ring(s: Surface, ring_vertices, harmonics: int = DEFAULT_HARMONICS,
              tolerance: float = DEFAULT_TOLERANCE) -> tuple[Surface, RingFit, bool]:
    """``(surface, fit, trimmed)``: ``s`` cut along the smooth level curve below the
    jagged ring (``trimmed`` True), or ``s`` itself when the ring is not jagged or
    the cut would not leave the same ring topology (one new ring in place of the old)."""
    from .levelset import cut_surface_full
    from .topology import boundary_loops

    fit = fit_ring(s, ring_vertices, harmonics)
    if not is_jagged(fit, tolerance):
        return s, fit, False
    g = fit.height(s.points)
    level = float(fit.residual.min())
    # cut only near the ring: the part of the surface within a few jaggedness of
    # its mean plane band (the rest of the surface is far below or elsewhere)
    reach = fit.jaggedness + 2.0 * fit.median_edge
    v = np.asarray(ring_vertices, np.int64)
    from scipy.spatial import cKDTree

    dist = cKDTree(s.points[v]).query(s.points, distance_upper_bound=4.0 * reach)[0]
    near_pt = dist <= 4.0 * reach
    region = near_pt[s.triangles].all(1) & (g[s.triangles].min(1) > level - reach)
    cut = cut_surface_full(s, g, level, snap=TRIM_SNAP, region=region)
    drop = (cut.side > 0) & region[cut.parent]
    out = cut.surface.select_cells(~drop, compact=True)
    out.field_data.pop("_original_point_ids", None)
    if len(boundary_loops(out.triangles)) != len(boundary_loops(s.triangles)):
        return s, fit, False
    return out, fit, True


__all__ = ["RingFit", "fit_ring", "is_jagged", "trim_ring", "DEFAULT_HARMONICS", "DEFAULT_TOLERANCE"]
