"""Regularising a jagged boundary ring by an exact level-set cut of its surface.

A segmentation gives an open surface whose rings are voxel staircases: the rim
goes up and down across the ring's mean plane by about a voxel (and crosses the
staircase steps of the wall).  A band built between such a ring and another one
(the surface connection, §2.1.1) inherits the zigzag and folds over itself or the
rim of the surface.  This kernel replaces the jagged rim by a smooth one *within
the surface*:

1. the ring's mean plane (centroid ``c``, Newell normal), oriented so that ``u``
   points out of the surface across the ring (away from the ring's neighbours);
2. the height of the rim over the plane is fitted, by least squares, by a tilt
   (a linear function of the in-plane coordinates) plus a short Fourier series
   ``F(t)`` of the ring's arc-length parameter ``t`` ∈ [0, 1) (``harmonics``
   terms, at most one per 8 ring points: 2 is a saddle as a mitral annulus has;
   a voxel zigzag, a few points long, stays in the residual) — arc length, not
   the polar angle round ``c``, so a crescent-shaped ring is fitted as well as a
   round one;
3. ``g(q) = (q − c)·u − F(t(q))`` on the surface points near the ring, ``t(q)``
   the parameter of the closest point of the ring polyline: its residual on the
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

#: Fourier terms of the fitted rim height (at most one per 8 ring points; 2 is a saddle)
DEFAULT_HARMONICS = 6
#: a ring is jagged when its residual spread exceeds this × its median edge
DEFAULT_TOLERANCE = 0.2
#: the cut's snap (fraction of an edge): no slivers narrower than this
TRIM_SNAP = 0.15


@dataclass
class RingFit:
    centre: np.ndarray
    up: np.ndarray          # unit: out of the surface across the ring
    ring: np.ndarray        # (n, 3) the ring's points, in order
    arc: np.ndarray         # (n,) arc-length parameter of each ring point, in [0, 1)
    plane: np.ndarray       # (2, 3): the in-plane directions e1, e2 (a tilt term each)
    coeffs: np.ndarray      # tilt along e1, e2, then a0, a1, b1, a2, b2, ...
    residual: np.ndarray    # g on the ring points
    median_edge: float

    @property
    def jaggedness(self) -> float:
        return float(self.residual.max() - self.residual.min()) if len(self.residual) else 0.0

    def height(self, q: np.ndarray, reach: float | None = None) -> np.ndarray:
        """g(q) for points ``q`` (n, 3); with ``reach``, points farther than it from the
        ring get -inf (below any level: a cut keeps them)."""
        from .distance import point_polyline_distance, ring_segments

        q = np.asarray(q, np.float64).reshape(-1, 3)
        n = len(self.ring)
        d, closest, seg = point_polyline_distance(q, self.ring, ring_segments(n), upper_bound=reach,
                                                  workers=1, return_index=True)
        out = np.full(len(q), -np.inf)
        ok = seg >= 0
        a, b = ring_segments(n)[seg[ok]].T
        la = np.linalg.norm(self.ring[b] - self.ring[a], axis=1)
        frac = np.divide(np.linalg.norm(closest[ok] - self.ring[a], axis=1), la, out=np.zeros(len(a)), where=la > 0)
        end = np.where(b == 0, 1.0, self.arc[b])
        t = self.arc[a] + frac * (end - self.arc[a])
        d = q[ok] - self.centre
        out[ok] = d @ self.up - _design(d @ self.plane.T, t, (len(self.coeffs) - 3) // 2) @ self.coeffs
        return out


def _basis(t: np.ndarray, k: int) -> np.ndarray:
    cols = [np.ones_like(t)]
    for j in range(1, k + 1):
        cols += [np.cos(2 * np.pi * j * t), np.sin(2 * np.pi * j * t)]
    return np.stack(cols, 1)


def _design(xy: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """Least-squares columns: the two tilt terms (in-plane coordinates) and the Fourier terms."""
    return np.column_stack([xy, _basis(t, k)])


def fit_ring(s: Surface, ring_vertices, harmonics: int = DEFAULT_HARMONICS) -> RingFit:
    """The smooth curve fitted to a boundary ring of ``s`` (see the module docstring)."""
    v = np.asarray(ring_vertices, np.int64)
    p = s.points[v]
    c = p.mean(0)
    n = np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(0)
    nn = np.linalg.norm(n)
    n = n / nn if nn > 0 else np.array([0.0, 0.0, 1.0])
    # the surface's side: its vertices next to the ring (not on it) lie below the rim; they
    # are the other corners of the triangles at the ring (no edge table of the whole surface)
    on = np.zeros(s.n_points, bool)
    on[v] = True
    corners = s.triangles[on[s.triangles].any(1)].ravel()
    nb = corners[~on[corners]]
    if len(nb) and float(np.mean((s.points[nb] - c) @ n)) > 0:
        n = -n
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    total = float(seg.sum())
    arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / total if total > 0 else np.arange(len(v)) / max(len(v), 1)
    k = max(0, min(int(harmonics), len(v) // 8))
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 = a / np.linalg.norm(a)
    plane = np.stack([e1, np.cross(n, e1)])
    A = _design((p - c) @ plane.T, arc, k)
    coeffs = np.linalg.lstsq(A, (p - c) @ n, rcond=None)[0]
    fit = RingFit(c, n, p, arc, plane, coeffs, np.zeros(0), float(np.median(seg)) if len(seg) else 0.0)
    fit.residual = (p - c) @ n - A @ coeffs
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
    level = float(fit.residual.min())
    # cut only near the ring (the rest of the surface is far below or elsewhere): g is
    # evaluated within a few jaggedness and edges of the ring polyline, -inf beyond
    reach = fit.jaggedness + 2.0 * fit.median_edge
    g = fit.height(s.points, reach=4.0 * reach)
    region = np.isfinite(g)[s.triangles].all(1) & (g[s.triangles].min(1) > level - reach)
    g = np.where(np.isfinite(g), g, level - 4.0 * reach)
    cut = cut_surface_full(s, g, level, snap=TRIM_SNAP, region=region)
    drop = (cut.side > 0) & region[cut.parent]
    out = cut.surface.select_cells(~drop, compact=True)
    out.field_data.pop("_original_point_ids", None)
    if len(boundary_loops(out.triangles)) != len(boundary_loops(s.triangles)):
        return s, fit, False
    return out, fit, True


__all__ = ["RingFit", "fit_ring", "is_jagged", "trim_ring", "DEFAULT_HARMONICS", "DEFAULT_TOLERANCE"]
