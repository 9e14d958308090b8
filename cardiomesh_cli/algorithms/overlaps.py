"""Overlapping closed chambers resolved into a label map, then one multi-region mesh.

Whole-heart templates give every chamber and vessel its own closed surface, and
neighbours touch and interpenetrate: as one surface it self-intersects, and its union
(what fTetWild meshes) swallows the overlapped parts.  Here the overlaps are resolved
as a segmentation would resolve them: a voxel grid of edge ``voxel`` over the
surface's bounding box, every voxel centre given the label of the chamber containing
it (generalised winding number of the chamber's closed surface ≥ 1/2, libigl's fast
winding number, in chunks), where several contain it the one of highest priority
(default: the chamber of smaller enclosed volume, so that a small structure poking
into a large one is kept whole; or an explicit order of tags), then one discrete
flying-edges surface per label with a few Taubin passes (as the ``seg-heart`` sample
builds its surfaces, :mod:`cardiomesh_cli.samples.segmentation`), touching labels
sharing faces, and the multi-region meshing of a label map's surfaces
(:func:`multi_region.label_tetmesh`): one volume per chamber, every interface meshed
once.  On the way the label map is made meshable: a label's specks (pieces other
chambers cut off, below 1 % of its largest piece) are dropped, gaps of the outside
the chambers enclose go to the nearest chamber, and where the labels' surfaces enclose
a sub-voxel pocket of the outside, or fold through one another where two labels meet
the outside across a cube's diagonal (which the pocket flips and local smoothing of
:func:`multi_region.separate_labels` do not undo), the few voxels there are relabelled
and the surfaces extracted again (:data:`POCKET_ROUNDS` rounds at most).

A *chamber* is a connected component of the surface (a closed, manifold,
non-self-intersecting piece, as :func:`overlapping_chambers` checks); its label is its
tag (the tag of most of its area when it has several); components of one tag are one
chamber (their winding numbers add up, so a shell made of two surfaces is one
chamber).  The boundary of the mesh is the voxel surface (faces of about 0.7 ×
``voxel``), not the input's triangles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface, VolumeMesh
from ..kernels.topology import unique_sorted

#: Taubin passes on the resolved labels' surfaces (as the seg-heart sample's default)
SMOOTHING = 5
#: winding-number queries per batch (memory: a few arrays of this length)
CHUNK = 1_000_000
#: a label's piece smaller than this fraction of the label's largest piece is dropped
SPECK_FRACTION = 0.01
#: the voxel is at most this fraction of the smallest chamber's extent (else refused)
MIN_VOXELS_ACROSS = 4


@dataclass
class Chambers:
    """The chambers of a surface: tag per chamber, its triangles, its enclosed volume."""

    tags: list[int]
    triangles: list[np.ndarray]       # the surface's triangle ids of each chamber
    volumes: np.ndarray               # enclosed volume of each chamber (signed volume of its surface)
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.tags)


def chambers(s: Surface) -> Chambers:
    """Group the connected components of ``s`` into chambers by tag (majority tag by area)."""
    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    tags = s.with_tags_or(1).astype(np.int64)
    area = topology.triangle_areas(s.points, s.triangles)
    comp_vol = topology.component_signed_volumes(s.points, s.triangles, lab, n)
    # majority tag of each component, by area
    u, inv = np.unique(tags, return_inverse=True)
    acc = np.zeros((n, len(u)))
    np.add.at(acc, (lab, inv), area)
    major = u[np.argmax(acc, axis=1)]
    notes = []
    mixed = np.flatnonzero((acc > 0).sum(axis=1) > 1)
    for c in mixed[:3]:  # a few notes at most
        present = ", ".join(str(int(t)) for t in u[acc[c] > 0])
        notes.append(f"a closed component with tags {present} is taken as tag {int(major[c])} (most of its area)")
    out_tags, out_tris, vols = [], [], []
    for t in unique_sorted(major):  # loop over chambers (few)
        comps = np.flatnonzero(major == t)
        out_tags.append(int(t))
        out_tris.append(np.flatnonzero(np.isin(lab, comps)))
        vols.append(float(comp_vol[comps].sum()))
    return Chambers(out_tags, out_tris, np.abs(np.array(vols)), notes)


def overlapping_chambers(s: Surface) -> Chambers | None:
    """The chambers of ``s`` when its only defect is that distinct closed components cross
    each other (each component closed, manifold, without degenerate triangles and without
    self-intersections of its own, at least two components, and the whole surface
    self-intersecting); None otherwise."""
    from ..kernels import topology
    from ..validate import failures

    if not s.n_cells:
        return None
    n, lab = topology.triangle_components(s.n_points, s.triangles)
    if n < 2 or n > 250:
        return None
    for c in range(n):  # loop over components (few)
        sub = s.triangles[lab == c]
        used, inv = np.unique(sub, return_inverse=True)
        piece = Surface(s.points[used], inv.reshape(-1, 3), None)
        if failures(piece, ("finite", "no_degenerate", "closed", "manifold", "no_self_intersections")):
            return None
    if not failures(s, ("no_self_intersections",)):
        return None
    ch = chambers(s)
    return ch if len(ch) >= 2 else None


def parse_priority(text: str | None) -> list[int] | None:
    """``"T1,T2,..."`` → [T1, T2, ...] (InputError naming ``priority``)."""
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",")]
    try:
        tags = [int(p) for p in parts]
    except ValueError:
        raise InputError(f"priority must be comma-separated integer tags (got {text!r})", param="priority") from None
    return check_priority(tags)


def check_priority(tags: list[int] | None) -> list[int] | None:
    if tags is not None and len(set(tags)) != len(tags):
        raise InputError(f"priority lists a tag twice (got {','.join(map(str, tags))})", param="priority")
    return tags


def check_voxel(voxel: float) -> None:
    if not (isinstance(voxel, (int, float)) and np.isfinite(voxel) and voxel > 0):
        raise InputError(f"voxel must be a positive length (got {voxel})", param="voxel")


def _order(ch: Chambers, priority: list[int] | None) -> np.ndarray:
    """Chamber indices from the highest priority to the lowest."""
    by_volume = list(np.argsort(ch.volumes, kind="stable"))
    if not priority:
        return np.array(by_volume, np.int64)
    unknown = [t for t in priority if t not in ch.tags]
    if unknown:
        raise InputError(f"priority names tag {unknown[0]}, which is no chamber's tag (tags: "
                         f"{', '.join(map(str, ch.tags))})", param="priority")
    first = [ch.tags.index(t) for t in priority]
    return np.array(first + [i for i in by_volume if i not in first], np.int64)


def _grid_axes(s: Surface, voxel: float) -> list[np.ndarray]:
    from ..samples.segmentation import _grid

    return _grid(s.points.min(0), s.points.max(0), voxel)


def grid_voxels(s: Surface, voxel: float) -> int:
    """How many voxels the grid at ``voxel`` has (for the budget check before any work)."""
    lo, hi = s.points.min(0), s.points.max(0)
    n = [np.ceil(b / voxel) - np.floor(a / voxel) + 5 for a, b in zip(lo, hi)]
    return int(min(float(np.prod(n)), 1e300))


def estimate_elements(s: Surface, voxel: float) -> float:
    """Elements the resolution makes: the grid's voxels, or the tetrahedra along the voxel
    surface (about 2 triangles per voxel face of the boundary, a few tetrahedra each),
    whichever is larger."""
    from ..kernels import topology

    check_voxel(voxel)
    area = float(topology.triangle_areas(s.points, s.triangles).sum()) if s.n_cells else 0.0
    return max(float(grid_voxels(s, voxel)), 8.0 * area / voxel ** 2)


@dataclass
class Resolution:
    """A label map resolved from overlapping chambers."""

    labels: np.ndarray        # (nx, ny, nz) uint8: 0 outside, i + 1 for chamber i
    axes: list[np.ndarray]
    voxel: float
    order: np.ndarray         # chamber indices, highest priority first
    inside: np.ndarray        # voxels inside each chamber (before the overlaps are given away)
    given: np.ndarray         # voxels of each chamber given to chambers of higher priority
    kept: np.ndarray          # voxels each chamber keeps
    dropped: np.ndarray       # voxels dropped as specks (pieces cut off by other chambers)
    filled: int               # gap voxels (outside, enclosed by chambers) given to the nearest chamber


def resolve(s: Surface, ch: Chambers, voxel: float, priority: list[int] | None = None) -> Resolution:
    """The label map of the chambers at ``voxel`` (see the module's docstring)."""
    import igl
    from scipy import ndimage

    from ..kernels import topology

    check_voxel(voxel)
    order = _order(ch, priority)
    axes = _grid_axes(s, voxel)
    shape = tuple(len(a) for a in axes)
    if len(ch) > 254:
        raise MeshError(f"{len(ch)} chambers: at most 254 can be resolved into a label map")
    V = np.ascontiguousarray(s.points, np.float64)
    labels = np.zeros(shape, np.uint8)
    inside = np.zeros(len(ch), np.int64)
    given = np.zeros(len(ch), np.int64)
    # lowest priority painted first, the higher ones over it
    for i in order[::-1]:  # loop over chambers (few)
        F = np.ascontiguousarray(s.triangles[ch.triangles[i]], np.int64)
        sign = 1.0 if topology.signed_volume(V, F) >= 0 else -1.0
        lo, hi = V[unique_sorted(F)].min(0), V[unique_sorted(F)].max(0)
        # only the voxels in the chamber's bounding box
        sl = [slice(int(np.searchsorted(a, l - 1e-9 * (1 + abs(l)))), int(np.searchsorted(a, h, side="right")))
              for a, l, h in zip(axes, lo, hi)]
        sub = [a[x] for a, x in zip(axes, sl)]
        ext = tuple(len(a) for a in sub)
        if min(ext) == 0:
            continue
        mask = np.zeros(int(np.prod(ext)), bool)
        ny, nz = ext[1], ext[2]
        plane = ny * nz
        step = max(1, CHUNK // max(plane, 1))
        yz = np.stack(np.meshgrid(sub[1], sub[2], indexing="ij"), -1).reshape(-1, 2)
        for x0 in range(0, ext[0], step):  # loop over chunks of x planes
            xs = sub[0][x0:x0 + step]
            Q = np.empty((len(xs) * plane, 3))
            Q[:, 0] = np.repeat(xs, plane)
            Q[:, 1:] = np.tile(yz, (len(xs), 1))
            w = sign * np.asarray(igl.fast_winding_number(V, F, Q)).reshape(-1)
            mask[x0 * plane:(x0 + len(xs)) * plane] = w >= 0.5
        mask = mask.reshape(ext)
        inside[i] = int(mask.sum())
        view = labels[tuple(sl)]
        lost = np.bincount(view[mask], minlength=len(ch) + 1)[1:]   # voxels the lower ones give to i
        given += lost
        view[mask] = i + 1
    # one connected piece per label (6-connected, as the seg-heart sample): the specks other
    # chambers cut off are dropped
    dropped = np.zeros(len(ch), np.int64)
    for i in range(len(ch)):  # loop over chambers (few)
        comp, n = ndimage.label(labels == i + 1)
        if n > 1:
            sizes = np.bincount(comp.ravel())[1:]
            small = np.flatnonzero(sizes < SPECK_FRACTION * sizes.max()) + 1
            if len(small):
                drop = np.isin(comp, small)
                dropped[i] = int(drop.sum())
                labels[drop] = 0
    # gaps: outside voxels enclosed by chambers (not connected to the grid's border) become
    # part of the nearest chamber; a mesher needs every enclosed region to be a volume
    bg, _ = ndimage.label(labels == 0)
    border = unique_sorted(np.concatenate([bg[[0, -1]].ravel(), bg[:, [0, -1]].ravel(), bg[:, :, [0, -1]].ravel()]))
    gap = (bg > 0) & ~np.isin(bg, border)
    filled = int(gap.sum())
    if filled:
        # in the gaps' bounding box and a voxel around it (the chambers enclosing them are there)
        idx = np.nonzero(gap)
        box = tuple(slice(max(int(i.min()) - 1, 0), int(i.max()) + 2) for i in idx)
        sub, g = labels[box], gap[box]
        near = ndimage.distance_transform_edt(sub == 0, return_distances=False, return_indices=True)
        sub[g] = sub[tuple(near)][g]
    kept = np.bincount(labels.ravel(), minlength=len(ch) + 1)[1:len(ch) + 1].astype(np.int64)
    gone = [ch.tags[i] for i in range(len(ch)) if kept[i] == 0]
    if gone:
        raise MeshError(f"voxel {voxel:g}: tag {gone[0]} keeps no voxel (it is thinner than a voxel, or inside "
                        "chambers of higher priority)", hint="use a smaller `voxel`, or give the tag a higher "
                        "`priority`", param=("voxel", "priority"))
    return Resolution(labels, axes, float(voxel), order, inside, given, kept, dropped, filled)


def label_map_surface(res: Resolution, ch: Chambers, smoothing: int | None = None) -> Surface:
    """One closed flying-edges surface per label of ``res``, points merged (touching labels
    share faces), ``smoothing`` Taubin passes, tagged with the chambers' tags (as the
    seg-heart sample builds its surfaces)."""
    from ..samples.segmentation import _flying_edges, _merge_grid_points, _outward, taubin

    pts, tris, tags = [], [], []
    offset = 0
    for i in range(len(ch)):  # loop over chambers (few)
        p, t = _flying_edges(res.labels, res.axes, res.voxel, i + 1)
        if not len(t):
            continue
        t = _outward(p, t)
        pts.append(p)
        tris.append(t + offset)
        tags.append(np.full(len(t), ch.tags[i], np.int32))
        offset += len(p)
    origin = np.array([a[0] for a in res.axes])
    p, t = _merge_grid_points(np.vstack(pts), np.vstack(tris), origin, res.voxel)
    p = taubin(p, t, SMOOTHING if smoothing is None else smoothing)
    return Surface(p, t, np.concatenate(tags))


#: rounds of filling the outside pockets the labels' surfaces enclose (see :func:`_pockets`)
POCKET_ROUNDS = 6


def _pockets(surface: Surface, ls, voxel: float) -> np.ndarray:
    """Centres of the outside pockets of a label map's surfaces: closed pieces of the outside
    faces (joined through edges of two outside faces only) other than the surface's true
    outside, smaller than a voxel.  Where two labels meet a voxel of the outside across a
    cube's diagonal the labels' surfaces can enclose such a sub-voxel pocket; a mesher
    finds a region there that is no label's volume and fails."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..kernels import topology

    out = ls.triangles[ls.sides[:, 0] == 0]
    if not len(out):
        return np.zeros((0, 3))
    info = topology.edge_info(out)
    tri = np.repeat(np.arange(len(out)), 3)
    two = info.counts[info.halfedge_edge] == 2
    order = np.argsort(info.halfedge_edge[two], kind="stable")
    t2 = tri[two][order]
    g = coo_matrix((np.ones(len(t2) // 2), (t2[0::2], t2[1::2])), shape=(len(out), len(out)))
    n, lab = connected_components(g, directed=False)
    if n == 1:
        return np.zeros((0, 3))
    P = surface.points
    vol = np.abs(topology.component_signed_volumes(P, out, lab, n))
    small = np.flatnonzero(vol < voxel ** 3)
    if not len(small):
        return np.zeros((0, 3))
    centre = np.zeros((n, 3))
    np.add.at(centre, lab, P[out].mean(axis=1))
    centre /= np.bincount(lab, minlength=n)[:, None]
    return centre[small]


def _tangles(surface: Surface, ls) -> np.ndarray:
    """Centres of the labels' crossing triangles when :func:`multi_region.separate_labels`
    cannot separate them (empty when it can): where two labels meet the outside across a
    cube's diagonal, their outside faces can fold through each other."""
    from .multi_region import _crossings, separate_labels

    try:
        separate_labels(surface.points, ls)
    except MeshError:
        pairs = _crossings(surface.points, ls.triangles, ls.sides)
        return surface.points[ls.triangles[unique_sorted(pairs)]].mean(axis=1)
    return np.zeros((0, 3))


def _fill_pockets(res: Resolution, where: np.ndarray, wide: bool = False) -> int:
    """The voxels at the corners of the grid cell holding each of ``where`` (``wide``: the
    3 × 3 × 3 voxels around the nearest voxel) relabelled: the outside ones among them given
    to the chamber most of their face neighbours belong to, or, with no outside one (a
    pocket between three or more labels, which their surfaces do not close), those of the
    cell's least common label given to its most common one.  Returns the voxels changed."""
    o = np.array([a[0] for a in res.axes])
    if wide:
        base = np.rint((where - o) / res.voxel).astype(np.int64) - 1
        r = [0, 1, 2]
    else:
        base = np.floor((where - o) / res.voxel).astype(np.int64)
        r = [0, 1]
    offs = np.array(np.meshgrid(r, r, r, indexing="ij")).reshape(3, -1).T
    shape = np.array(res.labels.shape)
    base = base[np.all((base >= 1) & (base + offs.max() < shape - 1), axis=1)]
    L = res.labels
    nb = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    changed = 0
    for b in np.unique(base, axis=0):  # loop over the pockets (a few)
        c = b + offs
        lab = L[c[:, 0], c[:, 1], c[:, 2]].astype(np.int64)
        if (lab == 0).any():
            c = c[lab == 0]
            q = c[:, None, :] + nb[None]
            around = L[q[..., 0], q[..., 1], q[..., 2]].astype(np.int64)          # (k, 6)
            counts = np.stack([(around == v).sum(axis=1) for v in range(1, int(L.max()) + 1)], axis=1)
            ok = counts.max(axis=1) > 0
            L[c[ok, 0], c[ok, 1], c[ok, 2]] = (np.argmax(counts[ok], axis=1) + 1).astype(np.uint8)
            changed += int(ok.sum())
        else:
            u, k = np.unique(lab, return_counts=True)
            if len(u) < 2:
                continue
            few = lab == u[np.argmin(k)]
            L[c[few, 0], c[few, 1], c[few, 2]] = np.uint8(u[np.argmax(k)])
            changed += int(few.sum())
    return changed


def overlap_tetmesh(s: Surface, voxel: float, size: float | None = None, size_values: np.ndarray | None = None,
                    volume_tag: int | None = None, optimize: bool = True, threads: int = 1,
                    priority: list[int] | None = None, ch: Chambers | None = None,
                    max_elements: int | None = None
                    ) -> tuple[VolumeMesh, list[str], dict[int, tuple[float, float, float]]]:
    """One conforming multi-region mesh of overlapping closed chambers: the overlaps resolved
    into a label map at ``voxel`` (:func:`resolve`), its surfaces (:func:`label_map_surface`)
    meshed one volume per chamber (:func:`multi_region.label_tetmesh`).  Returns (mesh,
    notes): what was done, and each chamber's volume enclosed by its surface, resolved
    (the voxels it keeps) and meshed."""
    from .. import console
    from ..kernels.cells import signed6
    from .multi_region import label_surfaces, label_tetmesh

    check_voxel(voxel)
    check_priority(priority)
    if max_elements is not None:
        est = estimate_elements(s, voxel)
        if not est <= max_elements:
            raise InputError(f"voxel {voxel:g} would make about {est:.3g} voxels or tetrahedra, more than "
                             f"`max_elements` {max_elements}", hint="use a larger `voxel`, or raise `max_elements` "
                             "if the machine has the memory", param=("voxel", "max_elements"))
    if ch is None:
        ch = chambers(s)
    if len(ch) < 2:
        raise InputError(f"voxel: the surface is {len(ch)} chamber (one tag's closed components): nothing can overlap",
                         hint="mesh it without `voxel`", param="voxel")
    from ..kernels import topology

    for t, tri in zip(ch.tags, ch.triangles):  # loop over chambers (few)
        open_edges = int((topology.edge_info(s.triangles[tri]).counts == 1).sum())
        if open_edges:
            raise InputError(f"voxel: tag {t}'s surface is not closed ({open_edges} boundary edges): every chamber "
                             "must be a closed surface", hint="extract the closed chambers first ('cardiomesh "
                             "extract --tags ...'), or repair the surface", param="voxel")
    extent = min(float(np.ptp(s.points[unique_sorted(s.triangles[t])], axis=0).min()) for t in ch.triangles)
    if voxel > extent / MIN_VOXELS_ACROSS:
        raise InputError(f"voxel {voxel:g} is too coarse: the smallest chamber is {extent:.3g} across (use at most "
                         f"1/{MIN_VOXELS_ACROSS} of it, {extent / MIN_VOXELS_ACROSS:.3g})", param="voxel")
    with console.step(f"resolving the overlaps of {len(ch)} chambers on a {voxel:g} voxel grid"):
        res = resolve(s, ch, voxel, priority)
        pocket_voxels, tangled = 0, 0
        for _ in range(POCKET_ROUNDS + 1):  # loop over rounds (a few)
            ls_surface = label_map_surface(res, ch)
            ls = label_surfaces(ls_surface)
            if ls is None:
                from .repair import label_interface_triangles

                if not len(label_interface_triangles(ls_surface)):
                    raise MeshError(f"voxel {voxel:g}: no two chambers touch once resolved (nothing overlaps)",
                                    hint="mesh the surface without `voxel`", param="voxel")
                raise MeshError(f"voxel {voxel:g}: the resolved labels' surfaces are not a clean label map (a "
                                "label touches itself through an edge or a corner)", hint="try another `voxel`",
                                param="voxel")
            where, wide = _pockets(ls_surface, ls, voxel), False
            if not len(where):
                where, wide = _tangles(ls_surface, ls), True
                if not len(where):
                    break
                tangled += 1
            k = _fill_pockets(res, where, wide) or (not wide and _fill_pockets(res, where, True))
            if not k:
                break
            pocket_voxels += k
        res.kept[:] = np.bincount(res.labels.ravel(), minlength=len(ch) + 1)[1:len(ch) + 1]
    sv = None
    if size_values is not None:
        from scipy.spatial import cKDTree

        _, near = cKDTree(s.points).query(ls_surface.points)
        sv = np.asarray(size_values, np.float64)[near]
    m, notes = label_tetmesh(ls_surface, ls, size, sv, volume_tag, optimize, threads)
    # volumes: enclosed by each chamber's surface, resolved (kept voxels), meshed
    tv = signed6(m.points, m.cells) / 6.0
    first = int(volume_tag) if volume_tag is not None else int(max(ls.labels)) + 1
    vol_of_tag = {int(t): first + k for k, t in enumerate(ls.labels)}
    meshed = {t: float(tv[m.volume_tags == v].sum()) for t, v in vol_of_tag.items()}
    v3 = voxel ** 3
    who = ("priority " + ", ".join(str(ch.tags[i]) for i in res.order) + " (first wins)") if priority else \
        "the chamber of smaller enclosed volume wins"
    gaps = res.filled + pocket_voxels
    head = (f"overlaps resolved: {len(ch)} closed chambers became a label map on a {voxel:g} voxel grid "
            f"({int(np.prod(res.labels.shape))} voxels; where chambers overlap {who}"
            + (f"; {gaps} voxel(s) of gaps and sub-voxel pockets the chambers enclose relabelled to a neighbour"
               if gaps else "")
            + f"), one flying-edges surface per label ({SMOOTHING} Taubin passes, {ls_surface.n_cells} triangles) "
            "meshed as one region per chamber; the boundary is the voxel surface, not the input's triangles")
    per = []
    for i in range(len(ch)):  # loop over chambers (few)
        t = ch.tags[i]
        enc = float(ch.volumes[i])
        given = res.given[i] * v3
        gained = (res.kept[i] - res.inside[i] + res.given[i] + res.dropped[i]) * v3
        why = ([f"{given:.4g} given to chambers of higher priority"] if given else []) + (
            [f"{res.dropped[i] * v3:.3g} dropped as specks"] if res.dropped[i] else []) + (
            [f"{gained:.3g} of gaps gained"] if gained > 0 else [])
        per.append(f"tag {t} volume: {enc:.6g} enclosed → {res.kept[i] * v3:.6g} resolved"
                   + (f" ({', '.join(why)})" if why else "") + f" → {meshed.get(t, 0.0):.6g} meshed")
    out_notes = ch.notes + [head] + notes + per
    volumes = {int(ch.tags[i]): (float(ch.volumes[i]), float(res.kept[i] * v3), meshed.get(ch.tags[i], 0.0))
               for i in range(len(ch))}
    return m, out_notes, volumes
