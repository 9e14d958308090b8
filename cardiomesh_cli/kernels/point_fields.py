"""Point fields on triangle surfaces: points of some tags, adjacency, smoothing,
filling invalid values, and the Dirichlet Laplace–Beltrami solve the algorithms share."""

from __future__ import annotations

from typing import Iterable
import numpy as np
from ..errors import InputError, MeshError


# --------------------------------------------------------------------------- helpers

def tag_points(n_points: int, triangles: np.ndarray, tags: np.ndarray | None,
               selected: Iterable[int]) -> np.ndarray:
    """Boolean point mask: the vertices of the triangles whose tag is in ``selected``."""
    sel = list(selected)
    mask = np.zeros(n_points, bool)
    if not sel or tags is None:
        return mask
    tri_mask = np.isin(tags, np.asarray(sel, dtype=tags.dtype))
    mask[triangles[tri_mask].ravel()] = True
    return mask


def point_adjacency(n_points: int, triangles: np.ndarray):
    """Symmetric 0/1 vertex adjacency matrix (CSR) through triangle edges."""
    from scipy.sparse import coo_matrix

    t = np.asarray(triangles, np.int64)
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    a = coo_matrix((np.ones(len(i)), (i, j)), shape=(n_points, n_points)).tocsr()
    a.data[:] = 1.0
    return a


def smooth_point_field(n_points: int, triangles: np.ndarray, values: np.ndarray,
                       iterations: int = 10, relaxation: float = 0.5,
                       mask: np.ndarray | None = None) -> np.ndarray:
    """Local averaging of a point array (the smoothed mesh size ĥ of Section 2.3.3).

    Each iteration replaces a value by ``(1 − λ) v + λ · mean(neighbours)``.  Every
    new value is a convex combination of old ones, so the result stays within
    ``[min v, max v]`` — a smoothed size never goes below the smallest size asked
    for.  ``mask`` limits the points that change (others act as fixed data).
    """
    if not 0.0 < relaxation <= 1.0:
        raise InputError(f"smoothing relaxation {relaxation} must be in (0, 1]")
    if iterations < 0:
        raise InputError(f"smoothing iterations {iterations} must be >= 0")
    v = np.asarray(values, np.float64).copy()
    if iterations == 0 or len(triangles) == 0:
        return v
    a = point_adjacency(n_points, triangles)
    deg = np.asarray(a.sum(1)).ravel()
    active = deg > 0
    if mask is not None:
        active &= np.asarray(mask, bool)
    inv_deg = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    lo, hi = v.min(axis=0), v.max(axis=0)
    for _ in range(int(iterations)):
        avg = (a @ v) * (inv_deg if v.ndim == 1 else inv_deg[:, None])
        new = (1.0 - relaxation) * v + relaxation * avg
        v[active] = new[active]
    # round-off can step an ulp outside the range; the promise is exact
    return np.clip(v, lo, hi)


def fill_invalid(n_points: int, triangles: np.ndarray, values: np.ndarray,
                 valid: np.ndarray) -> np.ndarray:
    """Fill invalid point values by averaging valid neighbours, ring by ring."""
    v = np.asarray(values, np.float64).copy()
    valid = np.asarray(valid, bool).copy()
    if valid.all() or not valid.any():
        return v
    a = point_adjacency(n_points, triangles)
    while not valid.all():
        w = a @ valid.astype(np.float64)
        s = a @ np.where(valid, v, 0.0)
        new = (~valid) & (w > 0)
        if not new.any():
            break  # components with no valid value at all stay as they are
        v[new] = s[new] / w[new]
        valid |= new
    return v




def dirichlet_solve(points: np.ndarray, triangles: np.ndarray, fixed_ids: np.ndarray, fixed_values: np.ndarray,
                    what: str = "Laplace–Beltrami solve", robust: bool = True) -> np.ndarray:
    """Δφ = 0 on the triangles given, φ fixed on ``fixed_ids``, natural (homogeneous
    Neumann) conditions on every other boundary; returns (n, d).  The shared
    Laplace–Beltrami kernel (``cardiomesh_cli.laplace``): one factorisation, all
    components.  A connected piece of the domain with no fixed point has no
    solution: a MeshError naming ``what``."""
    from .laplace import LaplaceBeltrami

    vals = np.asarray(fixed_values, np.float64).reshape(len(fixed_ids), -1)
    lb = LaplaceBeltrami(points, triangles, robust=robust)
    out = lb.solve(fixed_ids, vals)
    if len(lb.unconstrained):   # the solver leaves such a piece 0; it is undefined
        bad = lb.unconstrained
        raise MeshError(f"{what}: a part of the domain ({bad.size} points, e.g. point {int(bad[0])}) "
                        "touches no region with known values or Dirichlet ring: the solution is undefined there",
                        hint="add its tag to the known/zero tags or impose a ring value")
    return np.asarray(out, np.float64).reshape(len(points), -1)
