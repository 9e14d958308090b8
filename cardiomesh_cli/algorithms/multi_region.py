"""Multi-region tetrahedral meshing of a label map's surfaces.

A segmentation exported label by label, or one flying-edges pass over a label map,
gives each label a closed surface of its own; where two labels touch they share
faces (the same three vertices, once per label).  As one surface that is
non-manifold (three or four triangles on the interface's border edges), and
meshing each label apart leaves two copies of every interface and tiny gaps.

Here the shared faces are the *interfaces*: every distinct triangle is kept once,
with the pair of labels on its two sides (0 outside), the triangles are grouped into
patches (connected pieces of one pair), each label's boundary shells are surface loops
of those patches, and gmsh meshes one volume per label and shell, every interface
patch meshed once and shared by the tetrahedra on both sides.  The surface is kept
exactly (every distinct input triangle is a face of the tetrahedra).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError
from ..mesh import Surface, VolumeMesh


@dataclass
class LabelSurfaces:
    """A label map's surfaces, each distinct triangle once."""

    triangles: np.ndarray    # (k, 3) distinct triangles, as the lower label's copy winds them
    sides: np.ndarray        # (k, 2) labels on the two sides (lower, higher; 0: the outside)
    labels: np.ndarray       # the labels, ascending
    n_interfaces: int        # distinct triangles two labels share

    def pairs(self) -> list[tuple[int, int]]:
        return sorted({(int(a), int(b)) for a, b in self.sides})


def label_surfaces(s: Surface) -> LabelSurfaces | None:
    """The label-map reading of ``s``, or None when ``s`` is not one: it needs triangles
    repeated under two different tags, each tag's own triangles closed and manifold
    (every edge used exactly twice within the tag), and no triangle in more than two tags."""
    from ..kernels import topology
    from .repair import _triangle_keys, label_interface_triangles

    if not s.has_tags or s.n_cells < 8:
        return None
    from ..validate import SurfaceFacts

    # shared faces make non-manifold edges at their borders: a manifold surface is no label
    # map, and its edge table is the one tetmesh's own checks use next (cached)
    if not len(SurfaceFacts.of(s).edges.nonmanifold) or not len(label_interface_triangles(s)):
        return None
    tags = np.asarray(s.tags, np.int64)
    labels = np.unique(tags)
    if labels.min() <= 0:
        return None  # 0 stands for the outside here
    for t in labels:  # loop over labels (few)
        info = topology.edge_info(s.triangles[tags == t])
        if not np.all(info.counts == 2):
            return None
    key = _triangle_keys(s.triangles)
    order = np.lexsort((tags, key))
    k = key[order]
    start = np.r_[True, k[1:] != k[:-1]]
    grp = np.cumsum(start) - 1
    size = np.bincount(grp)
    if size.max() > 2:
        return None
    first = order[start]
    lo = tags[first]
    hi = np.zeros(len(first), np.int64)
    two = size == 2
    second = order[np.flatnonzero(start)[two] + 1]
    hi[two] = tags[second]
    if np.any(hi[two] == lo[two]):
        return None  # a triangle repeated within one label: repair's business
    # the outside (0) first: sides (0, t) for a label's own faces, (a, b) for an interface
    sides = np.stack([np.where(two, lo, 0), np.where(two, hi, lo)], axis=1)
    return LabelSurfaces(s.triangles[first].copy(), sides, labels, int(two.sum()))


#: rounds of local smoothing that may untangle the labels' crossing faces (measured on
#: seg-heart at 1.5-2 mm voxels: 1-4 rounds when it works; a fold it cannot undo stays)
UNTANGLE_ROUNDS = 8


def _adjacency(T: np.ndarray, n: int):
    """(vertex adjacency as a CSR matrix of ones, degree per vertex) of triangles ``T``."""
    from scipy.sparse import coo_matrix

    e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    e = np.vstack([e, e[:, ::-1]])
    A = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    A.data[:] = 1.0
    return A, np.maximum(np.asarray(A.sum(axis=1)).ravel(), 1.0)


def star_crossings(points: np.ndarray, T: np.ndarray, sides: np.ndarray | None = None) -> np.ndarray:
    """Pairs of triangles sharing exactly one corner where the edge of one opposite that
    corner passes through the other: the folds next to a label map's triple lines, which
    the self-intersection test skips (it leaves out triangles that share a vertex) and
    gmsh refuses ("a segment and a facet intersect")."""
    from ..kernels.intersect import _segments_hit_triangles

    T = np.asarray(T, np.int64)
    v = T.ravel()
    t = np.repeat(np.arange(len(T)), 3)
    if sides is not None:
        # only the corners where patches of different side pairs meet (the triple lines)
        key = np.repeat(sides[:, 0] * (int(sides.max()) + 1) + sides[:, 1], 3)
        lo = np.full(len(points), np.iinfo(np.int64).max)
        hi = np.full(len(points), -1)
        np.minimum.at(lo, v, key)
        np.maximum.at(hi, v, key)
        keep = (lo != hi)[v]
        v, t = v[keep], t[keep]
    order = np.argsort(v, kind="stable")
    v, t = v[order], t[order]
    pairs = []
    for d in range(1, int(np.bincount(v).max(initial=1))):  # loop over star sizes (tens at most)
        same = v[d:] == v[:-d]
        if not same.any():
            break
        pairs.append(np.stack([t[:-d][same], t[d:][same], v[d:][same]], axis=1))
    if not pairs:
        return np.zeros((0, 2), np.int64)
    a, b, c = np.concatenate(pairs).T
    shared = (T[a][:, :, None] == T[b][:, None, :]).sum(axis=(1, 2))
    a, b, c = a[shared == 1], b[shared == 1], c[shared == 1]
    P = np.asarray(points, np.float64)
    hit = np.zeros(len(a), bool)
    for X, Y in ((a, b), (b, a)):
        rest = T[X][T[X] != c[:, None]].reshape(-1, 2)  # the edge of X opposite the shared corner
        hit |= _segments_hit_triangles(P[rest[:, 0]], P[rest[:, 1]], P[T[Y, 0]], P[T[Y, 1]], P[T[Y, 2]])
    return np.stack([a[hit], b[hit]], axis=1)


def _crossings(points, T, sides):
    from ..kernels.intersect import self_intersecting_pairs

    return np.concatenate([self_intersecting_pairs(points, T), star_crossings(points, T, sides)])


def untangle(points: np.ndarray, ls: LabelSurfaces) -> tuple[np.ndarray, int, int]:
    """(points, crossing pairs found, points moved): where the labels' faces cross (each
    label smoothed on its own folds the thin slivers next to a triple line), the points of
    the crossing triangles and their neighbours move halfway to the mean of their
    neighbours, round by round, until nothing crosses.  Shared faces stay shared (they are
    the same vertices).  MeshError when ``UNTANGLE_ROUNDS`` rounds do not suffice."""
    T = ls.triangles
    pairs = _crossings(points, T, ls.sides)
    found = len(pairs)
    if not found:
        return points, 0, 0
    n = len(points)
    A, deg = _adjacency(T, n)
    P = np.array(points, np.float64, copy=True)
    moved = np.zeros(n, bool)
    best, stalled = len(pairs), 0
    for _ in range(UNTANGLE_ROUNDS):
        seed = np.zeros(n)
        seed[T[pairs.ravel()].ravel()] = 1.0
        ring = (seed > 0) | (A @ seed > 0)
        P[ring] = 0.5 * P[ring] + 0.5 * (A @ P)[ring] / deg[ring, None]
        moved |= ring
        pairs = _crossings(P, T, ls.sides)
        if not len(pairs):
            return P, found, int(moved.sum())
        stalled = 0 if len(pairs) < best else stalled + 1
        best = min(best, len(pairs))
        if stalled >= 2:  # two rounds without fewer crossings: a fold smoothing does not undo
            break
    raise MeshError(f"the labels' surfaces cross each other ({found} pairs of triangles) and local smoothing "
                    f"did not separate them ({len(pairs)} left)", param="engine")


#: attempts after gmsh named a point where the labels' faces intersect
GMSH_RETRIES = 2


def _smooth_near(points: np.ndarray, T: np.ndarray, where: np.ndarray, radius: float) -> tuple[np.ndarray, int]:
    """Points within ``radius`` of any of ``where`` and their neighbours moved halfway to the
    mean of their neighbours (a few rounds): (points, how many moved)."""
    from scipy.spatial import cKDTree

    n = len(points)
    A, deg = _adjacency(T, n)
    near = np.zeros(n)
    for idx in cKDTree(points).query_ball_point(where, radius):  # loop over the named points (few)
        near[idx] = 1.0
    ring = (near > 0) | (A @ near > 0)
    P = np.array(points, np.float64, copy=True)
    for _ in range(3):
        P[ring] = 0.5 * P[ring] + 0.5 * (A @ P)[ring] / deg[ring, None]
    return P, int(ring.sum())


def _patches(ls: LabelSurfaces, n_points: int) -> tuple[np.ndarray, int]:
    """Patch id per distinct triangle: connected pieces (through edges) of one side pair."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..kernels import topology

    T = ls.triangles
    info = topology.edge_info(T)
    tri_of_he = np.repeat(np.arange(len(T)), 3)
    pair_key = ls.sides[:, 0] * (int(ls.sides.max()) + 1) + ls.sides[:, 1]
    # half-edges of one edge joined when their triangles have the same side pair
    e, order = topology.sort_with_order(info.halfedge_edge)
    t = tri_of_he[order]
    same = (e[1:] == e[:-1]) & (pair_key[t[1:]] == pair_key[t[:-1]])
    g = coo_matrix((np.ones(int(same.sum()), np.int8), (t[1:][same], t[:-1][same])), shape=(len(T), len(T)))
    n, lab = connected_components(g, directed=False)
    return lab, n


def _shells(ls: LabelSurfaces, patch: np.ndarray, points: np.ndarray):
    """Per label: its volumes as (outer patch list, [hole patch lists]), from the nesting
    of the label's closed shells (a shell inside an odd number of the label's others is a hole)."""
    from .gmsh_volume import surface_regions

    volumes = []
    for t in ls.labels:  # loop over labels (few)
        mine = np.flatnonzero((ls.sides == t).any(axis=1))
        sub = Surface(points, ls.triangles[mine], None)
        lab, n_comp, parent, depth = surface_regions(sub)
        comp_patches = [np.unique(patch[mine[lab == c]]).tolist() for c in range(n_comp)]
        for c in range(n_comp):  # loop over shells (few)
            if depth[c] % 2 == 0:
                holes = [comp_patches[j] for j in np.flatnonzero(parent == c)]
                volumes.append((int(t), comp_patches[c], holes))
    return volumes


def _gmsh_label_volumes(points, triangles, patch, n_patches, volumes, size, size_values, optimize, threads,
                        terminal=False):
    """The gmsh part (run in a forked child): node tags, coordinates, tetrahedra per volume."""
    from .gmsh_volume import _gmsh_session, _set_sizes

    gmsh = _gmsh_session(terminal)
    try:
        gmsh.model.add("cardiomesh-labels")
        n = len(points)
        ents = []
        for p in range(n_patches):  # loop over patches (tens)
            e = gmsh.model.addDiscreteEntity(2, p + 1)
            if p == 0:
                gmsh.model.mesh.addNodes(2, e, np.arange(1, n + 1, dtype=np.uint64),
                                         np.ascontiguousarray(points, np.float64).ravel())
            tri = triangles[patch == p]
            gmsh.model.mesh.addElementsByType(e, 2, [], (tri + 1).astype(np.uint64).ravel())
            ents.append(e)
        vols = []
        for _, outer, holes in volumes:  # loop over volumes (few)
            loops = [gmsh.model.geo.addSurfaceLoop([ents[p] for p in outer])]
            loops += [gmsh.model.geo.addSurfaceLoop([ents[p] for p in h]) for h in holes]
            vols.append(gmsh.model.geo.addVolume(loops))
        gmsh.model.geo.synchronize()
        _set_sizes(gmsh, Surface(points, triangles, None), size, size_values, "auto")
        gmsh.option.setNumber("General.NumThreads", int(threads))
        gmsh.option.setNumber("Mesh.Algorithm3D", 10)
        gmsh.option.setNumber("Mesh.Optimize", 1 if optimize else 0)
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:
            raise MeshError(f"gmsh could not mesh the labels' volumes ({' '.join(str(exc).split())[:160]})",
                            hint="repair the surface ('cardiomesh repair' separates the labels) and mesh each "
                                 "label on its own", param="engine") from None
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        cells = []
        for v in vols:
            _, en = gmsh.model.mesh.getElementsByType(4, v)
            cells.append(np.asarray(en, np.int64).reshape(-1, 4))
    finally:
        gmsh.finalize()
    return np.asarray(node_tags, np.int64), np.asarray(coords, np.float64).reshape(-1, 3), cells


def label_tetmesh(s: Surface, ls: LabelSurfaces, size: float | None = None, size_values: np.ndarray | None = None,
                  volume_tag: int | None = None, optimize: bool = True, threads: int = 1
                  ) -> tuple[VolumeMesh, list[str]]:
    """Tetrahedra of every label of a label map's surfaces (:func:`label_surfaces`), the
    interfaces shared.  Volume tags ``volume_tag + i`` for the i-th label (ascending;
    default one above the largest label); boundary faces keep their label, each
    interface pair (a, b) gets the face tag after the volume tags.  Returns (mesh, notes)."""
    import re

    from ..kernels.cells import signed6
    from .gmsh_volume import GmshCrashed, _carry_surface_point_data, gmsh_nodes, run_gmsh

    labels = [int(t) for t in ls.labels]
    if volume_tag is None:
        volume_tag = max(labels) + 1
    vol_of_label = {t: volume_tag + i for i, t in enumerate(labels)}
    points, crossed, moved = untangle(s.points, ls)
    patch, n_patches = _patches(ls, s.n_points)
    volumes = _shells(ls, patch, points)
    found_at = re.compile(r"intersect at point \(([-+0-9.eE]+),([-+0-9.eE]+),([-+0-9.eE]+)\)")
    lines: list[str] = []

    h = float(np.median(np.linalg.norm(points[ls.triangles[:, 1]] - points[ls.triangles[:, 0]], axis=1)))
    moved_near, named = 0, 0
    for attempt in range(GMSH_RETRIES + 1):
        lines.clear()
        try:
            node_tags, coords, cells = run_gmsh(
                _gmsh_label_volumes, points, ls.triangles, patch, n_patches, volumes, size, size_values, optimize,
                threads, what="meshing the labels' volumes", hint="remesh each label first", listen=lines.append)
            break
        except GmshCrashed:
            raise
        except MeshError:
            # gmsh's own check of the surface is stricter than ours (triangles that share a
            # corner and overlap): it names the point; smooth there and try again
            where = [tuple(float(v) for v in m.groups()) for m in map(found_at.search, lines) if m]
            if not where or attempt == GMSH_RETRIES:
                raise
            points, k = _smooth_near(points, ls.triangles, np.array(where), 2.0 * h)
            moved_near += k
            named += len(where)
    n = s.n_points
    coords, remap = gmsh_nodes(node_tags, coords, n, "mesh each label on its own")
    tets = remap[np.concatenate(cells)]
    vtags = np.concatenate([np.full(len(c), vol_of_label[t], np.int32) for c, (t, _, _) in zip(cells, volumes)])
    if not len(tets):
        raise MeshError("gmsh produced no tetrahedra", param="engine")
    pts = coords.copy()
    pts[:n] = points  # bit-exact surface (the input's, or untangled)
    vol = signed6(pts, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    # face tags: a label's own faces keep it, interface pairs get the numbers after the volume tags
    pairs = [p for p in ls.pairs() if p[0] != 0]
    next_tag = max(vol_of_label.values()) + 1
    pair_tag = {p: next_tag + i for i, p in enumerate(pairs)}
    ftags = np.where(ls.sides[:, 0] == 0, ls.sides[:, 1], 0).astype(np.int32)
    for p, t in pair_tag.items():  # loop over interface pairs (few)
        ftags[(ls.sides[:, 0] == p[0]) & (ls.sides[:, 1] == p[1])] = t
    out = VolumeMesh(pts, tets, "tetra", vtags, ls.triangles.copy(), ftags, tags_source=s.tags_source)
    _carry_surface_point_data(s, out)
    _check_labels_kept(out, ls)
    why = ([f"{crossed} pairs of the labels' triangles crossed"] if crossed else []) + (
        [f"gmsh found {named} intersection(s)"] if named else [])
    kept = ("the surface is kept exactly" if not why else
            f"the surface is kept except {moved + moved_near} points smoothed locally where " + " and ".join(why))
    notes = [f"engine: conforming, one volume per label (a label map's surfaces: {len(labels)} labels, "
             f"{ls.n_interfaces} faces two labels share, meshed once as {len(pairs)} interface(s); {kept})",
             "volume tags: " + ", ".join(f"{vol_of_label[t]} = inside of tag {t}" for t in labels)]
    if pairs:
        notes.append("interface face tags: " + ", ".join(f"{t} = between tags {a} and {b}" for (a, b), t in pair_tag.items()))
    return out, notes


def _check_labels_kept(out: VolumeMesh, ls: LabelSurfaces) -> None:
    """Every distinct triangle is a tet face: a label's own faces once (the boundary),
    an interface twice (one tet on each side); no other boundary face."""
    from ..kernels.cells import in_sorted, keys_fit, tet_face_groups, tri_keys

    if not keys_fit(out.n_points):
        return
    u, counts = tet_face_groups(out)
    t = ls.triangles
    k = tri_keys(t[:, 0], t[:, 1], t[:, 2])
    pos = np.searchsorted(u, k)
    found = (pos < len(u)) & (u[np.minimum(pos, len(u) - 1)] == k)
    want = np.where(ls.sides[:, 0] == 0, 1, 2)
    wrong = int((~found).sum() + (found & (counts[np.minimum(pos, len(u) - 1)] != want)).sum())
    foreign = int((~in_sorted(u[counts == 1], np.sort(k[want == 1]))).sum())
    if wrong or foreign:
        raise MeshError(f"the volume mesh does not keep the labels' surfaces ({wrong} input triangles missing or "
                        f"not shared as they should be, {foreign} boundary faces not in the input)", param="engine")
