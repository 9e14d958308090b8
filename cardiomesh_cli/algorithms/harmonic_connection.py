"""The harmonic-connection algorithm (Fedele & Quarteroni, Section 2.1.3).

1. select Γ_IN ⊂ Σ_IN and Γ_REF ⊂ Σ_REF (labels, near:X,Y,Z, or the closest pair);
2. rigid registration of Γ_IN onto Γ_REF (none | centres | ICP, optionally a
   global step first), applied to the whole Σ_IN;
3. the vector d_REF from each Γ_IN vertex to its closest point on Γ_REF; when
   closest points do not run round Γ_REF in order (rings of different shapes),
   the order-preserving arc-length correspondence nearest to them is used, so
   the deformed ring is a simple curve on Γ_REF;
4./5. φ = 0 on the vertices of the fixed tags (Γ0 and everything beyond it) and
   on the rings named by ``fixed_rings``; homogeneous Neumann on the other rings;
6. the vector Laplace–Beltrami problem (one factorisation, three solves);
7. warp Σ_IN by φ: Γ_IN now lies on Γ_REF;
8. cut Σ_IN^DEF exactly where its distance from Γ_REF equals h, keep the far part;
9. surface-connect the new ring to Γ_REF and remesh the band at h (Σ_REF and
   the fixed tags untouched: bit-identical);
10. optionally remesh the deformed part at h (fixed tags excluded).

Tags: Σ_REF and Σ_IN keep theirs (untagged: 2 and 1), the band gets ``band_tag``
(default: one more than the largest).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface
from ..kernels.topology import unique_sorted

#: width (× h) of the seam of the deformed input remeshed with the connecting band
SEAM_WIDTH = 3.0
#: MMG's gradation next to the frozen edges of the seam and band remeshes: its default
#: 2.3 lets size-h triangles meet fine frozen edges as slivers (worst triangle 0.37 /
#: 0.26 / 0.07 at 10k / 100k / 1M triangles; 0.62 / 0.42 / 0.38 with 1.3, measured by
#: benchmarks/bench_connect.py's harmonic case).  Not used by the boolean connection,
#: whose band came out worse with it (0.11 on the test union).
REQUIRED_GRADATION = 1.3


def _arclength(points: np.ndarray) -> tuple[np.ndarray, float]:
    seg = np.linalg.norm(np.roll(points, -1, 0) - points, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    return s, float(seg.sum())


def _point_at(ring: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of the closed polyline at arc-length fractions t ∈ [0, 1)."""
    s, L = _arclength(ring)
    seg = np.roll(ring, -1, 0) - ring
    segl = np.linalg.norm(seg, axis=1)
    x = (np.mod(t, 1.0)) * L
    i = np.clip(np.searchsorted(s, x, side="right") - 1, 0, len(ring) - 1)
    w = np.divide(x - s[i], segl[i], out=np.zeros_like(x), where=segl[i] > 0)
    return ring[i] + w[:, None] * seg[i]


def _param_on(ring: np.ndarray, closest: np.ndarray) -> np.ndarray:
    """Arc-length fraction on ``ring`` of points lying on it."""
    from ..kernels.distance import _segment_distance

    s, L = _arclength(ring)
    A, B = ring, np.roll(ring, -1, 0)
    d2, _ = _segment_distance(closest[:, None, :], A[None], B[None])
    j = np.argmin(d2, axis=1)
    AB = B[j] - A[j]
    l2 = np.einsum("ij,ij->i", AB, AB)
    w = np.divide(np.einsum("ij,ij->i", closest - A[j], AB), l2, out=np.zeros(len(j)), where=l2 > 0)
    return (s[j] + np.clip(w, 0, 1) * np.sqrt(l2)) / L


def ring_targets(ring_in: np.ndarray, ring_ref: np.ndarray) -> tuple[np.ndarray, str]:
    """Where each Γ_IN vertex goes on Γ_REF: (targets (n,3), 'closest' | 'arclength')."""
    from ..kernels.distance import point_ring_distance

    _, closest = point_ring_distance(ring_in, ring_ref)
    t = _param_on(ring_ref, closest)
    dt = np.mod(np.diff(np.concatenate([t, t[:1]])), 1.0)
    # in order iff the steps go round exactly once in one sense
    for sense, steps in ((1, dt), (-1, np.mod(-dt, 1.0))):
        if np.all(steps > 1e-12) and abs(steps.sum() - 1.0) < 1e-6:
            return closest, "closest"
    # order-preserving correspondence: t = t0 + sense * s_in, t0 fitted to the closest points
    s_in, L_in = _arclength(ring_in)
    u = s_in / L_in
    best = None
    for sense in (1, -1):
        ang = 2 * np.pi * (t - sense * u)
        t0 = np.angle(np.exp(1j * ang).mean()) / (2 * np.pi)
        tgt = _point_at(ring_ref, t0 + sense * u)
        err = float(np.linalg.norm(tgt - ring_in, axis=1).mean())
        if best is None or err < best[0]:
            best = (err, tgt)
    return best[1], "arclength"


def harmonic_connection(s_in: Surface, s_ref: Surface, ring_in: str | None = None, ring_ref: str | None = None,
                        registration: str = "icp", global_registration: bool = False,
                        fixed_tags: list[int] | None = None, fixed_rings: list[str] | None = None,
                        size: float = 1.0, remesh_deformed: bool = False, band_tag: int | None = None,
                        report: dict | None = None) -> Surface:
    """Σ = Σ_IN^DEF ∪ Σ_CON ∪ Σ_REF (see the module docstring).  An error about one of
    the inputs names it as parameter ``s_in`` or ``s_ref``."""
    from .boolean_connection import regularise_region
    from .surface_connection import (DEFAULT_TAG_1, DEFAULT_TAG_2, connect_ring_pairs, ring_mean_distance, select_ring_pair)
    from ..kernels.distance import point_ring_distance
    from ..kernels.laplace import LaplaceBeltrami
    from ..kernels.levelset import clip_surface
    from ..kernels.registration import apply_transform, register
    from .remeshing import remesh_surface
    from ..kernels.rings import extract_rings, select_ring

    report = {} if report is None else report
    if not size > 0:
        raise InputError(f"size {size} must be a positive length", param="size")
    fixed_tags = [int(t) for t in (fixed_tags or [])]
    s_in = s_in.copy()
    s_ref = s_ref.copy()
    if s_in.tags is None:
        s_in.tags = np.full(s_in.n_cells, DEFAULT_TAG_1, np.int32)
    if s_ref.tags is None:
        s_ref.tags = np.full(s_ref.n_cells, DEFAULT_TAG_2, np.int32)
    missing = sorted(set(fixed_tags) - set(unique_sorted(s_in.tags).tolist()))
    if missing:
        raise InputError(f"fixed_tags {', '.join(map(str, missing))} not on the input surface", param=("fixed_tags", "s_in"),
                         hint="tags present: " + ", ".join(map(str, unique_sorted(s_in.tags).tolist())))
    # 1. rings
    rings_in, rings_ref = extract_rings(s_in), extract_rings(s_ref)
    g_in, g_ref = select_ring_pair(rings_in, rings_ref, ring_in, ring_ref, "s_in", "s_ref", "ring_in", "ring_ref")
    fixed_ring_objs = [select_ring(rings_in, sel, "s_in", "fixed_rings") for sel in (fixed_rings or [])]
    if any(r.label == g_in.label for r in fixed_ring_objs):
        raise InputError(f"fixed_rings names the ring to deform ({g_in.label})", param=("fixed_rings", "s_in"))
    # 2. rigid registration of Γ_IN on Γ_REF, applied to all of Σ_IN
    def far_side(T):
        # the template must come to lie on the other side of Γ_REF than Σ_REF, with
        # its ring running against Γ_REF (so the connection is consistently oriented)
        n_ref = g_ref.normal
        c_ref = g_ref.centroid
        side_ref = float(np.dot(s_ref.points.mean(0) - c_ref, n_ref))
        side_in = float(np.dot(apply_transform(s_in.points, T).mean(0) - c_ref, n_ref))
        n_in = T[:3, :3] @ g_in.normal
        return side_ref * side_in < 0 and float(np.dot(n_in, n_ref)) < 0

    T = register(g_in.points, g_ref.points, registration, global_registration, accept=far_side)
    s_in.points = apply_transform(s_in.points, T)
    report["transform"] = T
    ring_pts = s_in.points[g_in.vertices]
    # 3. distance vector from Γ_IN to Γ_REF
    targets, how = ring_targets(ring_pts, g_ref.points)
    d_ref = targets - ring_pts
    report["ring_correspondence"] = how
    # 4./5. Dirichlet sets
    fixed = np.zeros(s_in.n_points, bool)
    if fixed_tags:
        fixed[s_in.triangles[np.isin(s_in.tags, fixed_tags)].ravel()] = True
    for r in fixed_ring_objs:
        fixed[r.vertices] = True
    if fixed[g_in.vertices].any():
        raise InputError(f"ring {g_in.label} touches a fixed tag or ring: it cannot both move and stay", param="s_in")
    zero_ids = np.flatnonzero(fixed)
    ids = np.concatenate([g_in.vertices, zero_ids])
    vals = np.vstack([d_ref, np.zeros((len(zero_ids), 3))])
    # 6. vector Laplace–Beltrami solve (one factorisation)
    lb = LaplaceBeltrami(s_in.points, s_in.triangles)
    phi = lb.solve(ids, vals)
    if len(lb.unconstrained):
        report["unconstrained_points"] = int(len(lb.unconstrained))
    # 7. warp; the ring lands exactly on its targets
    deformed = s_in.copy()
    deformed.points = s_in.points + phi
    deformed.points[g_in.vertices] = targets
    if zero_ids.size:
        deformed.points[zero_ids] = s_in.points[zero_ids]
    report["deformed"] = deformed
    report["ring_in_vertices"] = g_in.vertices.copy()
    report["phi"] = phi
    # 8. clip where the distance from Γ_REF is ≤ h
    d, _ = point_ring_distance(deformed.points, g_ref.points)
    moving = np.ones(deformed.n_points, bool)
    moving[zero_ids] = False
    clipped, _ = clip_surface(deformed, d, float(size), keep="above")
    if clipped.n_cells == 0:
        raise MeshError(f"the whole input lies within `size` {size} of the reference ring", param=("size", "s_in"))
    if fixed_tags:
        near_fixed = np.isin(deformed.tags, fixed_tags) & (d[deformed.triangles] < size).any(1)
        if near_fixed.any():
            raise MeshError(f"fixed tags lie within `size` {size} of the reference ring: the clip would cut them",
                            hint="use a smaller `size` or fix other tags", param=("size", "s_in"))
    # the cut leaves irregular points along the new ring: resample it (and the seam
    # next to it) at h first, as the boolean connection does before connecting
    new_rings = extract_rings(clipped)
    cand = sorted(new_rings, key=lambda r: ring_mean_distance(r.points, g_ref.points))
    if not cand:
        raise MeshError("no ring left on the deformed input after the clip", param="s_in")
    from scipy.spatial import cKDTree

    dseam, _ = cKDTree(cand[0].points).query(clipped.points, distance_upper_bound=SEAM_WIDTH * size)
    seam = np.isfinite(dseam)[clipped.triangles].any(1)
    if fixed_tags:
        seam &= ~np.isin(clipped.tags, fixed_tags)
    seam = regularise_region(clipped.triangles, seam)
    if fixed_tags:
        seam &= ~np.isin(clipped.tags, fixed_tags)
    clipped = remesh_surface(clipped, size, region=seam, keep_rings=False, required_gradation=REQUIRED_GRADATION)
    # 9. connect the new ring to Γ_REF
    new_rings = extract_rings(clipped)
    r_new = sorted(new_rings, key=lambda r: ring_mean_distance(r.points, g_ref.points))[0]
    ref_rings = extract_rings(s_ref)
    j_ref = [r.label for r in ref_rings].index(g_ref.label)
    if band_tag is None:
        band_tag = int(max(s_in.tags.max(), s_ref.tags.max())) + 1
    notes: list = []
    merged = connect_ring_pairs(s_ref, ref_rings, clipped, [r_new], [(j_ref, 0)], [band_tag], flipped=notes)
    report["notes"] = notes
    report["rings"] = (g_in.label, g_ref.label)
    n_ref_cells = s_ref.n_cells
    is_ref = np.zeros(merged.n_cells, bool)
    is_ref[:n_ref_cells] = True
    is_band = merged.tags == band_tag
    is_band[:n_ref_cells] = False
    is_in = ~is_ref & ~is_band
    frozen_in = is_in & np.isin(merged.tags, fixed_tags) if fixed_tags else np.zeros(merged.n_cells, bool)
    # remesh the band with a seam on the deformed side (Σ_REF and fixed tags frozen)
    if remesh_deformed:
        region = (is_band | is_in) & ~frozen_in
    else:
        from scipy.spatial import cKDTree

        bv = unique_sorted(merged.triangles[is_band])
        dd, _ = cKDTree(merged.points[bv]).query(merged.points, distance_upper_bound=1.5 * size)
        region = is_band | (is_in & np.isfinite(dd)[merged.triangles].any(1))
        region = regularise_region(merged.triangles, region) & ~is_ref & ~frozen_in
    out = remesh_surface(merged, size, region=region, required_gradation=REQUIRED_GRADATION)
    return out


__all__ = ["harmonic_connection", "ring_targets"]
