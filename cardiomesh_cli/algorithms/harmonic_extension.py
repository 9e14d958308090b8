"""Harmonic extension (Fedele & Quarteroni, Section 2.3.1, steps 1–7, eqs. 8–9):
extend point arrays known on some tags to the rest of the surface by a
Laplace–Beltrami solve."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence
import numpy as np
from ..errors import InputError
from ..kernels.point_fields import dirichlet_solve



@dataclass
class RingCondition:
    """A Dirichlet condition on a boundary ring: ``value`` None means 0 (--dirichlet-rings)."""
    label: str
    vertices: np.ndarray
    value: np.ndarray | None = None


@dataclass
class ExtensionResult:
    values: np.ndarray      # (n, d)
    domain: np.ndarray      # (n,) bool: points solved for (Σ_* interior + Neumann rings)
    dirichlet: np.ndarray   # (n,) bool: all fixed points (Γ_T, Γ_DIR, T, T_*)
    info: dict = field(default_factory=dict)


def harmonic_extend(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, values: np.ndarray,
                    from_tags: Sequence[int], zero_tags: Sequence[int] = (),
                    rings: Sequence[RingCondition] = (), robust: bool = True) -> ExtensionResult:
    """Section 2.3.1, steps 1–7.

    ``values`` (n, d) are known on the points of the ``from_tags`` triangles (T).
    Σ_* = Σ \\ T \\ T_*; Dirichlet on Γ_T = ∂T ∩ ∂Σ_* (the known values), 0 on the
    points of the ``zero_tags`` (T_*, eq. 9) and hence on their rings, the given
    constants on the chosen boundary rings (Γ_DIR), homogeneous Neumann on the
    other rings (Γ_NEU).  One factorisation, one solve per component (eq. 8).
    """
    P = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    n = len(P)
    vals = np.asarray(values, np.float64).reshape(n, -1)
    d = vals.shape[1]
    tags = np.asarray(tags)
    overlap = set(from_tags) & set(zero_tags)
    if overlap:
        raise InputError(f"tag {sorted(overlap)[0]} is both a known tag and a zero tag")
    tri_known = np.isin(tags, list(from_tags))
    tri_zero = np.isin(tags, list(zero_tags)) if zero_tags else np.zeros(len(F), bool)
    if not tri_known.any():
        raise InputError("the known tags have no triangles")
    tri_dom = ~tri_known & ~tri_zero                                   # steps 1 and 3
    known = np.zeros(n, bool)
    known[F[tri_known].ravel()] = True
    zero = np.zeros(n, bool)
    zero[F[tri_zero].ravel()] = True
    domain = np.zeros(n, bool)
    domain[F[tri_dom].ravel()] = True
    out = vals.copy()
    out[zero & ~known] = 0.0                                          # eq. (9), T_*
    fixed_val = np.full((n, d), np.nan)
    fixed_val[known] = vals[known]                                    # Γ_T (and T itself)
    fixed_val[zero & ~known] = 0.0                                    # rings of T_* (step 3)
    info = {"known_points": int(known.sum()), "zero_points": int((zero & ~known).sum()),
            "rings": {}}
    for rc in rings:                                                  # steps 4–5
        vid = np.asarray(rc.vertices, np.int64)
        if known[vid].all() or (zero[vid] & ~domain[vid]).all():
            raise InputError(f"ring {rc.label} lies in the known or zero region; its condition would have no effect")
        val = np.zeros(d) if rc.value is None else np.broadcast_to(np.asarray(rc.value, np.float64), (d,))
        clash = vid[known[vid] | (zero[vid])]
        if clash.size and not np.allclose(fixed_val[clash], val):
            raise InputError(f"ring {rc.label} touches the known or zero region (point {int(clash[0])}), "
                             "where a different value is already imposed")
        free = vid[~known[vid] & ~zero[vid]]
        fixed_val[free] = val
        info["rings"][rc.label] = {"points": int(len(vid)), "value": val.tolist()}
    is_fixed = ~np.isnan(fixed_val[:, 0])
    solve_pts = domain & ~is_fixed
    info["solved_points"] = int(solve_pts.sum())
    if solve_pts.any():
        fixed_ids = np.flatnonzero(is_fixed & domain)
        # the operator of Σ_* only (its triangles): natural (Neumann) conditions on its free rings
        sol = dirichlet_solve(P, F[tri_dom], fixed_ids, fixed_val[fixed_ids], "harmonic extension", robust)
        out[solve_pts] = sol[solve_pts]
    # the imposed values are kept bit-exact (never let the solver round them)
    fixed_dom = is_fixed & domain
    out[fixed_dom] = fixed_val[fixed_dom]
    return ExtensionResult(out, solve_pts, is_fixed | known | zero, info)


def _array_values(surface, name: str, known):
    from ..validate import require_point_array

    return require_point_array(surface, name, None, components=None, finite_on=known)


def extend_arrays(surface, arrays, from_tags, zero_tags=(), ring_values=None, dirichlet_rings=(),
                  robust: bool = True):
    """A copy of ``surface`` with each array in ``arrays`` harmonically extended from ``from_tags``.

    ``ring_values``: {selector: value (float or list)}; ``dirichlet_rings``: selectors
    of rings held at 0.  Returns (surface, ExtensionResult).
    """
    from ..kernels.point_fields import tag_points
    from ..validate import require_tags_exist
    from ..kernels.rings import extract_rings, select_ring

    arrays = list(arrays)
    if not arrays:
        raise InputError("give the arrays to extend with `arrays` A,B", param="arrays")
    if not surface.has_tags:
        raise InputError("no tags: the known region is given by tags")
    if not from_tags:
        raise InputError("give the tags where the arrays are known with `from_tags`", param="from_tags")
    require_tags_exist(surface, from_tags, None, "known tag")
    require_tags_exist(surface, zero_tags, None, "zero tag")
    known = tag_points(surface.n_points, surface.triangles, surface.tags, from_tags)
    blocks = [_array_values(surface, a, known) for a in arrays]
    widths = [b.shape[1] for b in blocks]
    values = np.hstack(blocks)
    values = np.where(np.isfinite(values), values, 0.0)
    rings = []
    selectors = [(s, None) for s in dirichlet_rings] + list((ring_values or {}).items())
    if selectors:
        all_rings = extract_rings(surface)
        used: dict[str, str] = {}
        for sel, val in selectors:
            ring = select_ring(all_rings, sel, None)
            if ring.label in used:
                raise InputError(f"ring {ring.label} is selected twice ({used[ring.label]!r} and {sel!r})")
            used[ring.label] = sel
            full = None
            if val is not None:
                v = np.atleast_1d(np.asarray(val, np.float64))
                parts = []
                for name, w in zip(arrays, widths):
                    if v.size == 1:
                        parts.append(np.full(w, v[0]))
                    elif v.size == w:
                        parts.append(v)
                    else:
                        raise InputError(f"ring_values {sel}: {v.size} components for array {name!r} with {w}",
                                         param="ring_values")
                full = np.concatenate(parts)
            rings.append(RingCondition(ring.label, ring.vertices, full))
    res = harmonic_extend(surface.points, surface.triangles, surface.tags, values, list(from_tags),
                          list(zero_tags), rings, robust=robust)
    out = surface.copy()
    col = 0
    for name, w, orig in zip(arrays, widths, blocks):
        v = res.values[:, col:col + w]
        col += w
        shape = np.asarray(surface.point_data[name]).shape
        out.point_data[name] = v.reshape(shape) if len(shape) > 1 else v[:, 0]
    return out, res
