"""The boolean-connection algorithm (Fedele & Quarteroni, Section 2.1.2).

1. signed distances d1 (Σ1's points from Σ2) and d2 (Σ2's from Σ1), pseudonormal sign;
2. exact cut of each surface at its zero level (``levelset``: triangles split, not removed);
3. keep Σ1*, Σ2*: difference Σ1+ and Σ2− (Σ2− flipped: it bounds the result from
   the other side), union Σ1+ and Σ2+, intersection Σ1− and Σ2−;
4./5. unsigned distance from each part's boundary rings, cut again at ε and keep
   D ≥ ε (optionally only on one surface);
6. remesh Σ1*, Σ2* at size h (whole, or a 3h band along the rings), rings resampled;
7. connect each ring of Σ1* to its nearest ring of Σ2* with the surface connection;
8. remesh each connecting band at size h (everything else bit-identical).

Output tags: Σ1* = 1, Σ2* = 2, the band of the k-th ring pair = 2 + k; the
input tags are kept in the cell array ``input_tag`` (0 on the bands).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface

TAG_1, TAG_2 = 1, 2
OPS = {"difference": ("above", "below", True), "union": ("above", "above", False),
       "intersection": ("below", "below", False)}
#: relative distance (× diagonal) under which a vertex counts as lying on the other surface
CONTACT_TOL = 1e-7


def _boundary_distance(s: Surface) -> np.ndarray:
    from ..kernels import topology
    from ..kernels.distance import point_polyline_distance

    be = topology.edge_info(s.triangles).boundary
    if len(be) == 0:
        return np.full(s.n_points, np.inf)
    return point_polyline_distance(s.points, s.points, be)[0]


def _clip_away_from_rings(s: Surface, eps: float) -> Surface:
    from ..kernels.levelset import clip_surface

    D = _boundary_distance(s)
    part, _ = clip_surface(s, D, eps, keep="above")
    return part


def _coplanar_area(s: Surface, d: np.ndarray, tol: float) -> float:
    from ..kernels import topology

    on = np.abs(d) <= tol
    tri_on = on[s.triangles].all(1)
    return float(topology.triangle_areas(s.points, s.triangles[tri_on]).sum())


def _remesh_part(s: Surface, h: float, band_only: bool, tag: int) -> Surface:
    from .remeshing import remesh_surface

    if not band_only:
        return remesh_surface(s, h, keep_rings=False)
    D = _boundary_distance(s)
    near = (D[s.triangles] < 3.0 * h).any(1)
    if not near.any():
        return s
    s = s.copy()
    tmp = tag + 1000
    s.tags = np.where(near, tmp, s.tags).astype(np.int32)
    out = remesh_surface(s, h, tags=[tmp], keep_rings=False)
    out.tags = np.where(out.tags == tmp, tag, out.tags).astype(np.int32)
    return out


#: the Hausdorff distance of the connecting bands' remesh, × size: a band is a smooth bridge the
#: connection made (a half-tube of about the clip distance's radius round a wall's rim), not data
#: to follow within MMG's default 0.1 × size, which asked for chords of ~1.2 mm on the 2 mm rim of
#: the lv-epi / lv-endo difference at size 2: 89-92 % of the edges in [h/2, 2h] (staircased pair,
#: 97.5 % smooth); at 0.3, 99.9 % at sizes 1 and 2, worst triangle 0.73-0.82, band areas within 0.5 %
BAND_HAUSDORFF = 0.3


def band_zone(s: Surface, band_tags, size: float, width: float = 1.5) -> np.ndarray:
    """Triangles of the bands plus those with a vertex within ``width`` × size of a band."""
    from scipy.spatial import cKDTree

    band = np.isin(s.tags, band_tags)
    from ..kernels.topology import unique_sorted

    bv = unique_sorted(s.triangles[band])
    d, _ = cKDTree(s.points[bv]).query(s.points, distance_upper_bound=width * size)
    near = np.isfinite(d)
    return regularise_region(s.triangles, band | near[s.triangles].any(1))


def regularise_region(tris: np.ndarray, mask: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Grow a triangle region so that its border has no notches or pinches:
    an outside triangle with two or three edges on the region joins it, and so
    do the triangles around a vertex where the region touches itself.  (A
    notch in a frozen border forces MMG into a sliver there.)"""
    from ..kernels import topology

    mask = np.asarray(mask, bool).copy()
    info = topology.edge_info(tris)
    he_edge = info.halfedge_edge.reshape(-1, 3)
    n = int(tris.max()) + 1 if len(tris) else 0
    for _ in range(iterations):
        in_count = np.bincount(he_edge[mask].ravel(), minlength=len(info.edges))
        # outside triangles sharing >= 2 edges with the region
        shared = (in_count[he_edge] > 0).sum(1)
        notch = ~mask & (shared >= 2)
        # pinched vertices: more than one outgoing border half-edge of the region
        sub = tris[mask]
        bhe = topology.boundary_halfedges(sub) if len(sub) else np.zeros((0, 2), np.int64)
        out_deg = np.bincount(bhe[:, 0], minlength=n) if len(bhe) else np.zeros(n, np.int64)
        pinch = out_deg > 1
        grow = notch | (~mask & pinch[tris].any(1))
        if not grow.any():
            break
        mask |= grow
    return mask


def check_parameters(clip_distance: float, size: float, clip_only: int | None = None) -> None:
    """The parameters' domain (InputError naming the parameter)."""
    if not (size > 0):
        raise InputError(f"size {size} must be a positive length", param="size")
    if not (clip_distance >= 0):
        raise InputError(f"clip_distance {clip_distance} must be ≥ 0", param="clip_distance")
    if clip_only not in (None, 1, 2):
        raise InputError(f"clip_only {clip_only}: give 1 or 2", param="clip_only")


def boolean_connection(s1: Surface, s2: Surface, op: str, clip_distance: float, size: float,
                       clip_only: int | None = None, remesh_band_only: bool = False,
                       report: dict | None = None) -> Surface:
    """Σ = Σ1 op Σ2 as one smooth, tagged, closed surface (see the module docstring).

    An error about one of the inputs names it as parameter ``s1`` or ``s2`` (the command
    layer turns that into the file's name)."""
    from .surface_connection import connect_ring_pairs, pair_rings
    from ..kernels.distance import point_surface_distance
    from ..kernels.levelset import clip_surface
    from .remeshing import remesh_surface
    from ..kernels.rings import extract_rings

    if op not in OPS:
        raise InputError(f"unknown operation {op!r}", hint="difference, union or intersection")
    check_parameters(clip_distance, size, clip_only)
    report = {} if report is None else report
    diag = max(s1.diagonal(), s2.diagonal()) or 1.0
    tol = CONTACT_TOL * diag
    # 1. signed distances both ways
    d1 = point_surface_distance(s1.points, s2.points, s2.triangles, signed=True)[0]
    d2 = point_surface_distance(s2.points, s1.points, s1.triangles, signed=True)[0]
    for s, d, name, other in ((s1, d1, "s1", "s2"), (s2, d2, "s2", "s1")):
        area = _coplanar_area(s, d, tol)
        if area > 1e-9 * diag * diag:
            raise MeshError(f"{area:.4g} (units²) of this surface lies exactly on `{other}` "
                            "(coplanar contact, e.g. base caps in the same plane): the intersection is not a "
                            "curve and the inside/outside split is undefined there", param=name,
                            hint="move one cap off the other's plane (a segmented endocardium pokes out "
                                 "through the base), or remove one cap and use 'connect surfaces'")
    if not ((d1 > tol).any() and (d1 < -tol).any() and (d2 > tol).any() and (d2 < -tol).any()):
        raise MeshError(f"the surfaces do not intersect (`s2` lies entirely "
                        f"{'inside' if (d1 < 0).all() or (d2 < 0).all() else 'outside'} of the other or apart)", param="s1",
                        hint="boolean connection needs surfaces that cross; use 'connect surfaces' for a gap")
    keep1, keep2, flip2 = OPS[op]
    # 2./3. exact cuts at the zero levels, keep the asked parts
    a, _ = clip_surface(s1, d1, 0.0, keep=keep1)
    b, _ = clip_surface(s2, d2, 0.0, keep=keep2)
    for part, name in ((a, "s1"), (b, "s2")):
        if part.n_cells == 0:
            raise MeshError(f"nothing of this surface is kept by the {op}", param=name)
    if flip2:
        b = Surface(b.points, b.triangles[:, [0, 2, 1]], b.tags, b.point_data, b.cell_data, {}, b.tags_source)
    # fresh tags; the input ones stay as a cell array
    for part, t in ((a, TAG_1), (b, TAG_2)):
        part.cell_data = {"input_tag": part.with_tags_or(0).astype(np.int32)}
        part.point_data = {}
        part.tags = np.full(part.n_cells, t, np.int32)
        part.field_data = {}
    report["intersection_rings"] = [len(extract_rings(a)), len(extract_rings(b))]
    # 4./5. clip at distance eps from the intersection rings
    if clip_distance > 0:
        if clip_only in (None, 1):
            a = _clip_away_from_rings(a, clip_distance)
        if clip_only in (None, 2):
            b = _clip_away_from_rings(b, clip_distance)
        for part, name in ((a, "s1"), (b, "s2")):
            if part.n_cells == 0:
                raise MeshError(f"clip_distance {clip_distance} removes all of this surface's kept part",
                                param=("clip_distance", name))
    # 6. remesh (whole, or the 3h band along the rings)
    a = _remesh_part(a, size, remesh_band_only, TAG_1)
    b = _remesh_part(b, size, remesh_band_only, TAG_2)
    # 7. connect each ring with its nearest partner
    r1, r2 = extract_rings(a), extract_rings(b)
    if not r1 or not r2:
        raise MeshError("no open ring left to connect after the clip (`clip_distance` is too large?)",
                        param=("s1", "clip_distance"))
    pairs = pair_rings(r1, r2)
    band_tags = [TAG_2 + 1 + k for k in range(len(pairs))]
    notes: list = []
    merged = connect_ring_pairs(a, r1, b, r2, pairs, band_tags, flipped=notes)
    report["ring_pairs"] = [(r1[i].label, r2[j].label, round(c, 6)) for i, j, c in pairs]
    report["notes"] = notes
    report["warnings"] = [
        f"connecting band {r1[i].label}-{r2[j].label} is only {c:.3g} wide (< h/2 = {0.5 * size:.3g}): the "
        f"surfaces meet at a shallow angle there; a larger clip distance ε gives better triangles"
        for i, j, c in pairs if c < 0.5 * size]
    # 8. remesh the connecting bands together with a seam of their neighbours (the
    # band is only ~2ε wide: with its rings frozen its triangles cannot become regular)
    out = remesh_surface(merged, size, region=band_zone(merged, band_tags, size), hausdorff=BAND_HAUSDORFF * size)
    if "input_tag" in out.cell_data:
        out.cell_data["input_tag"] = np.where(np.isin(out.tags, band_tags), 0, out.cell_data["input_tag"]).astype(np.int32)
    return out


__all__ = ["boolean_connection", "OPS", "TAG_1", "TAG_2"]
