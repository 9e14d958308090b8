"""The surface tagger's array taggers and tools (Section 2.2): simple-array,
clip-array, connectivity, constant, draw, and the curves between two tags; the
helpers they share with harmonic-array."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable
import numpy as np
from ...kernels import topology
from ...errors import InputError
from ...kernels.levelset import edge_info_sorted, unique_sorted, used_vertices
from ...mesh import Surface


DEFAULT_INSIDE_TAG = 2
DEFAULT_OUTSIDE_TAG = 1


# --------------------------------------------------------------------------- helpers

def active_cells(s: Surface, exclude: Iterable[int] = ()) -> np.ndarray:
    exclude = list(exclude)
    if not exclude:
        return np.ones(s.n_cells, bool)
    if s.tags is None:
        raise InputError("exclude needs a tagged surface (it has no tags)", param="exclude")
    missing = [t for t in exclude if not np.any(s.tags == t)]
    if missing:
        raise InputError(f"tag {', '.join(map(str, missing))} not on the surface",
                         hint="tags present: " + ", ".join(map(str, unique_sorted(s.tags))))
    act = ~np.isin(s.tags, exclude)
    if not act.any():
        raise InputError("every triangle is excluded: nothing to tag")
    return act


def base_tags(s: Surface, active: np.ndarray, outside_tag: int | None) -> np.ndarray:
    """Existing tags (or the default outside tag on an untagged surface); with an
    explicit ``outside_tag`` every active triangle starts with it."""
    if s.tags is None:
        tags = np.full(s.n_cells, DEFAULT_OUTSIDE_TAG if outside_tag is None else outside_tag, np.int32)
    else:
        tags = s.tags.astype(np.int32).copy()
        if outside_tag is not None:
            tags[active] = outside_tag
    return tags


def cell_values(s: Surface, f: np.ndarray) -> np.ndarray:
    """f at the barycentre of each triangle (the mean of its linear interpolant)."""
    return np.asarray(f, np.float64)[s.triangles].mean(1)


def inside_cells(v: np.ndarray, sigma: float | None, value_range, invert: bool) -> np.ndarray:
    if value_range is not None:
        a, b = value_range
        sel = (v >= a) & (v <= b)
        return ~sel if invert else sel
    return v >= sigma if invert else v <= sigma


def check_array(f, n_points: int, name: str = "array") -> np.ndarray:
    a = np.asarray(f)
    if a.dtype.kind not in "fiub":
        raise InputError(f"{name} is not numeric ({a.dtype})")
    if a.shape[0] != n_points:
        raise InputError(f"{name} has {a.shape[0]} values for {n_points} points")
    if a.ndim > 1 and a.reshape(n_points, -1).shape[1] != 1:
        raise InputError(f"{name} has {a.reshape(n_points, -1).shape[1]} components; a scalar is needed")
    a = a.astype(np.float64).reshape(-1)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} has non-finite values")
    return a


def check_level(f_active: np.ndarray, sigma, value_range, invert: bool, name: str, strict: bool):
    lo, hi = float(f_active.min()), float(f_active.max())
    rng = f"[{lo:.6g}, {hi:.6g}]"
    if value_range is not None:
        a, b = value_range
        if not a < b:
            raise InputError(f"value_range {a:g} {b:g}: the first value must be below the second", param="value_range")
        if b < lo or a > hi or (strict and (b <= lo or a >= hi)):
            raise InputError(f"range [{a:g}, {b:g}] outside the {name} range {rng}: the new tag would be empty")
        return
    if sigma is None:
        raise InputError("sigma (or `value_range`) is required", param=("sigma", "value_range"))
    empty = (sigma > hi or (strict and sigma >= hi)) if invert else (sigma < lo or (strict and sigma <= lo))
    if empty:
        raise InputError(f"value {sigma:g} outside the {name} range {rng}: the new tag would be empty")


# --------------------------------------------------------------------------- simple-array

def tagging_field(s: Surface, array: str | None = None, reference=None, signed: bool = False) -> tuple[np.ndarray, str]:
    """The array f the taggers cut, and its name: the point array ``array`` of ``s``,
    or the distance (signed: positive outside) from every point to ``reference``
    (anything with ``distance(points, signed) -> (d, closest)``, e.g. a
    :class:`cardiomesh_cli.reference.Reference`).  Exactly one of the two."""
    if (array is None) == (reference is None):
        raise InputError("give exactly one of `array` NAME or `reference` REF", param=("array", "reference"))
    if array is not None:
        if signed:
            raise InputError("signed goes with `reference`", param=("signed", "reference"))
        from ...validate import require_point_array

        return require_point_array(s, array, None), array
    d, _ = reference.distance(s.points, signed=signed)
    return np.asarray(d, np.float64), "distance"


def output_requirements(s: Surface) -> list[str]:
    """What a tagger's output must keep of its input ``s``: manifold, no degenerate
    triangles, and orientation / closedness when the input had them."""
    from ...validate import failures_each

    kept = failures_each(s, ("oriented", "closed"))
    return ["manifold", "no_degenerate"] + [r for r, problems in kept.items() if not problems]


def simple_array(s: Surface, f, sigma: float | None = None, *, value_range=None, inside_tag: int = DEFAULT_INSIDE_TAG,
                 outside_tag: int | None = None, invert: bool = False, exclude: Iterable[int] = (),
                 name: str = "array") -> Surface:
    """Tag the triangles whose barycentre value is ≤ σ (≥ σ with ``invert``, in
    [A, B] with ``value_range``) with ``inside_tag``; the triangles are untouched."""
    f = check_array(f, s.n_points, name)
    act = active_cells(s, exclude)
    fv = f[used_vertices(s.triangles[act], s.n_points)]
    check_level(fv, sigma, value_range, invert, name, strict=False)
    sel = inside_cells(cell_values(s, f), sigma, value_range, invert) & act
    if not sel.any():
        raise InputError(f"no triangle has its barycentre value on the tagged side of {sigma if value_range is None else value_range}: "
                         "the new tag would be empty")
    out = s.copy()
    out.tags = base_tags(s, act, outside_tag)
    out.tags[sel] = inside_tag
    return out


# --------------------------------------------------------------------------- clip-array

def clip_array(s: Surface, f, sigma: float | None = None, *, value_range=None, inside_tag: int = DEFAULT_INSIDE_TAG,
               outside_tag: int | None = None, invert: bool = False, exclude: Iterable[int] = (),
               name: str = "array", snap: float | None = None, store_as: str | None = None,
               remesh: bool = False, remesh_size: float | None = None) -> Surface:
    """Cut the triangles exactly on f = σ (and on f = A, f = B with a range) and
    tag the side where f ≤ σ (≥ σ with ``invert``).  The array ``store_as`` on the
    output holds f with the exact level on the cut.  ``remesh``: remesh the result
    (MMG) at ``remesh_size`` (default: the input's median edge length), keeping the
    tags and the new tag boundary as curves."""
    from ...kernels.levelset import DEFAULT_SNAP, cut_surface_full

    snap = DEFAULT_SNAP if snap is None else snap
    if not 0 <= snap < 0.5:
        raise InputError(f"snap {snap:g}: must be in [0, 0.5)", param="snap")
    if remesh_size is not None and not remesh_size > 0:
        raise InputError(f"remesh_size {remesh_size:g}: must be positive", param="remesh_size")
    f = check_array(f, s.n_points, name)
    act = active_cells(s, exclude)
    fv = f[used_vertices(s.triangles[act], s.n_points)]
    check_level(fv, sigma, value_range, invert, name, strict=True)
    if value_range is None:
        c = cut_surface_full(s, f, sigma, snap, region=act)
        sel = (c.side > 0) if invert else (c.side < 0)
        out, values, parent = c.surface, c.values, c.parent
    else:
        a, b = value_range
        c1 = cut_surface_full(s, f, a, snap, region=act)
        c2 = cut_surface_full(c1.surface, c1.values, b, snap, region=act[c1.parent])
        sel = (c1.side[c2.parent] > 0) & (c2.side < 0)
        if invert:
            sel = ~sel
        out, values, parent = c2.surface, c2.values, c1.parent[c2.parent]
    act_out = act[parent]
    sel &= act_out
    if not sel.any():
        raise InputError("the new tag would be empty")
    out.tags = base_tags(Surface(out.points, out.triangles, out.tags), act_out, outside_tag)
    out.tags[sel] = inside_tag
    if store_as:
        out.point_data[store_as] = values
    out.field_data.pop("_original_point_ids", None)
    if remesh:
        from ...kernels.quality import edge_lengths
        from ..remeshing import remesh_surface

        h = remesh_size if remesh_size is not None else float(np.median(edge_lengths(s.points, s.triangles)))
        out = remesh_surface(out, h)
    return out




def tag_border_edges(tris: np.ndarray, inside: np.ndarray, active: np.ndarray | None = None, info=None):
    """Undirected edges shared by an inside and an outside (active) triangle."""
    info = info if info is not None else edge_info_sorted(tris)
    he_tri = np.repeat(np.arange(len(tris)), 3)
    act = np.ones(len(tris), bool) if active is None else active
    cnt_in = np.bincount(info.halfedge_edge, weights=(inside & act)[he_tri], minlength=len(info.edges))
    cnt_out = np.bincount(info.halfedge_edge, weights=(~inside & act)[he_tri], minlength=len(info.edges))
    return info.edges[(cnt_in > 0) & (cnt_out > 0)], info


def chain_edges(edges: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """Order undirected edges into chains: [(vertex ids, closed)], deterministic.

    Vertices of degree > 2 (curves touching) end chains; a loop over the edges
    of the curves only."""
    if len(edges) == 0:
        return []
    adj: dict[int, list[int]] = {}
    for a, b in edges.tolist():
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    for v in adj:
        adj[v].sort()
    used = set()
    chains = []

    def walk(start, nxt):
        path = [start]
        prev, cur = start, nxt
        used.add((min(prev, cur), max(prev, cur)))
        while True:
            path.append(cur)
            if cur == start:
                return path[:-1], True
            if len(adj[cur]) != 2:
                return path, False
            a, b = adj[cur]
            nn = b if a == prev else a
            e = (min(cur, nn), max(cur, nn))
            if e in used:
                return path, False
            used.add(e)
            prev, cur = cur, nn

    # open chains first (from endpoints / junctions), then the loops
    for v in sorted(adj):
        if len(adj[v]) != 2:
            for w in adj[v]:
                if (min(v, w), max(v, w)) not in used:
                    chains.append(walk(v, w))
    for v in sorted(adj):
        for w in adj[v]:
            if (min(v, w), max(v, w)) not in used:
                chains.append(walk(v, w))
    return [(np.array(p, np.int64), closed) for p, closed in chains]




# --------------------------------------------------------------------------- connectivity, constant

def _edge_neighbour_pairs(s: Surface):
    """(a, b): the pairs of triangles sharing an edge.  From the surface's edge table
    when the input check computed it (``validate.SurfaceFacts`` remembers it for the
    live surface: no sort here), the other triangle of a half-edge being the sum of
    its edge's two triangle ids minus the smaller (integers below 2⁵³: exact in float64);
    else, or with an edge of more than two triangles, by one sort of the edge keys
    (``topology.triangle_pairs``: consecutive triangles of each edge)."""
    from ...validate import SurfaceFacts

    cache = SurfaceFacts.of(s)._cache   # read only: the facts already known, none computed here
    info = cache.get("edges")
    if info is None or (len(info.counts) and info.counts.max() > 2):
        a, b, _key = topology.triangle_pairs(s.triangles, s.n_points)
        return a, b
    cnt, inv = info.counts, info.halfedge_edge
    tri = np.repeat(np.arange(s.n_cells), 3)
    first = np.full(len(cnt), s.n_cells, np.int64)
    np.minimum.at(first, inv, tri)
    two = cnt == 2
    a = first[two]
    b = np.bincount(inv, weights=tri, minlength=len(cnt))[two].astype(np.int64) - a
    return a, b


def connectivity(s: Surface, offset: int | None = None, exclude: Iterable[int] = ()) -> tuple[Surface, dict]:
    """Each disconnected part (through shared edges) of each tag gets its own tag:
    the largest part of a tag keeps it, the others get ``offset``, ``offset+1``, …
    (default: one above the largest tag), in order of tag, then decreasing area."""
    act = active_cells(s, exclude)
    tags = s.with_tags_or(DEFAULT_OUTSIDE_TAG)
    m = s.n_cells
    a, b = _edge_neighbour_pairs(s)
    keep = tags[a] == tags[b]
    if not act.all():
        keep &= act[a] & act[b]
    ncomp, lab = topology.graph_components(m, a[keep], b[keep])
    area = topology.triangle_areas(s.points, s.triangles)  # by blocks: no (m, 3, 3) gather
    comp_area = np.bincount(lab, weights=area, minlength=ncomp)
    comp_tag = np.zeros(ncomp, np.int64)
    comp_tag[lab] = tags
    comp_act = np.zeros(ncomp, bool)
    comp_act[lab] = act
    # parts in order of decreasing area, the centroid breaking ties: centroids only for
    # the tags where two parts have the same (rounded) area
    groups = []
    need = np.zeros(ncomp, bool)
    for t in unique_sorted(comp_tag[comp_act]):   # loop over tags and their parts (few)
        comps = np.flatnonzero((comp_tag == t) & comp_act).tolist()
        rounded = [round(comp_area[c], 9) for c in comps]
        if len(set(rounded)) < len(rounded):
            need[comps] = True
        groups.append((t, comps, rounded))
    cen = np.zeros((ncomp, 3))
    if need.any():
        sel = need[lab]
        T, lab_n, area_n = s.triangles[sel], lab[sel], area[sel]
        for k in range(3):   # area-weighted centroids, column by column: the bits of P[T].mean(1) * area
            col = s.points[:, k]
            c = col[T[:, 0]] + col[T[:, 1]]
            c += col[T[:, 2]]
            c /= 3.0
            c *= area_n
            cen[:, k] = np.bincount(lab_n, weights=c, minlength=ncomp)
        cen /= np.maximum(comp_area, 1e-300)[:, None]
    nxt = int(tags.max()) + 1 if offset is None else int(offset)
    new_of_comp = comp_tag.copy()
    mapping = {}
    taken = set(unique_sorted(tags).tolist())
    for t, comps, rounded in groups:
        key = dict(zip(comps, rounded))
        comps = sorted(comps, key=lambda c: (-key[c], *np.round(cen[c], 6).tolist()))
        parts = [int(t)]
        for c in comps[1:]:
            while nxt in taken:
                nxt += 1
            new_of_comp[c] = nxt
            parts.append(nxt)
            taken.add(nxt)
            nxt += 1
        mapping[int(t)] = parts
    out = s.copy()
    out.tags = new_of_comp[lab].astype(np.int32)
    return out, mapping


def constant(s: Surface, tag: int = DEFAULT_INSIDE_TAG, exclude: Iterable[int] = ()) -> Surface:
    act = active_cells(s, exclude)
    out = s.copy()
    out.tags = base_tags(s, act, None)
    out.tags[act] = tag
    return out


# --------------------------------------------------------------------------- draw

def loop_control_points(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """The ordered control points of a closed loop read as a polyline (points in the
    order the segments first use them; a repeated closing point dropped)."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    segments = np.asarray(segments, np.int64).reshape(-1, 2)
    if len(segments):
        ids, first = np.unique(segments.ravel(), return_index=True)
        points = points[ids[np.argsort(first)]]
    if len(points) > 1 and np.allclose(points[0], points[-1]):
        points = points[:-1]
    return points


def draw_region(s: Surface, control_points, inside_point=None, *, inside_tag: int = DEFAULT_INSIDE_TAG,
                outside_tag: int | None = None, exclude: Iterable[int] = ()) -> tuple[Surface, dict]:
    """Tag the region enclosed by the closed loop through ``control_points`` (traced
    as shortest paths on the edge graph); the side containing ``inside_point``, or
    the smaller one."""
    from ...kernels import geodesic

    act = active_cells(s, exclude)
    cp = np.asarray(control_points, np.float64).reshape(-1, 3)
    if len(cp) < 3:
        raise InputError("a closed loop needs at least 3 control points")
    loop = geodesic.trace_loop(s, cp, active=act)
    region, parts = geodesic.enclosed_region(s, loop, inside_point, active=act)
    out = s.copy()
    out.tags = base_tags(s, act, outside_tag)
    out.tags[region] = inside_tag
    area = topology.triangle_areas(s.points, s.triangles)
    return out, {"loop_points": int(len(loop)), "parts": parts, "area": float(area[region].sum())}


# --------------------------------------------------------------------------- curves between tags

@dataclass
class Curve:
    label: str
    vertices: np.ndarray
    points: np.ndarray
    closed: bool
    tags: tuple[int, int] | None
    length: float


def tag_border_curves(s: Surface, t1: int, t2: int) -> list[Curve]:
    """The curves along edges shared by a ``t1`` and a ``t2`` triangle, ordered
    so that ``t1`` lies on the left (following ``t1``'s triangle orientation)."""
    if s.tags is None:
        raise InputError("the curves between two tags need a tagged surface")
    for t in (t1, t2):
        if not np.any(s.tags == t):
            raise InputError(f"tag {t} not on the surface", hint="tags present: " + ", ".join(map(str, unique_sorted(s.tags))))
    in1 = s.tags == t1
    in2 = s.tags == t2
    info = edge_info_sorted(s.triangles)
    he_tri = np.repeat(np.arange(s.n_cells), 3)
    c1 = np.bincount(info.halfedge_edge, weights=in1[he_tri], minlength=len(info.edges))
    c2 = np.bincount(info.halfedge_edge, weights=in2[he_tri], minlength=len(info.edges))
    edges = info.edges[(c1 > 0) & (c2 > 0)]
    if len(edges) == 0:
        raise InputError(f"tags {t1} and {t2} share no edge")
    # direction of each border edge as in its t1 triangle
    he = topology.halfedges(s.triangles)
    border = np.zeros(len(info.edges), bool)
    border[(c1 > 0) & (c2 > 0)] = True
    sel = border[info.halfedge_edge] & in1[he_tri]
    directed = {(int(a), int(b)) for a, b in he[sel]}
    curves = []
    for verts, closed in chain_edges(edges):
        if len(verts) >= 2 and (int(verts[0]), int(verts[1])) not in directed:
            verts = verts[::-1].copy()
            if closed:
                verts = np.roll(verts, 1)
        pts = s.points[verts]
        seg = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]) if closed else pts, axis=0), axis=1)
        curves.append(Curve("", verts, pts, closed, (t1, t2), float(seg.sum())))
    diag = s.diagonal() or 1.0
    curves.sort(key=lambda c: tuple(np.round(c.points.mean(0) / diag, 6).tolist()) + (-len(c.vertices),))
    return curves
