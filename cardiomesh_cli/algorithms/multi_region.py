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
exactly (every distinct input triangle is a face of the tetrahedra) except where the
labels' faces cross next to a triple line: there the sliver pockets between two labels are
given to one of them (an edge flip, :func:`pocket_flips`) and the points smoothed locally
(:func:`separate_labels`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError
from ..mesh import Surface, VolumeMesh
from ..kernels.topology import unique_sorted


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
    labels = unique_sorted(tags)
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
#: seg-heart at 0.6-2 mm voxels, smoothing 0-20, with the pockets flipped first: 1-5
#: rounds; a fold it cannot undo stays)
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


def _winding_label(sides: np.ndarray) -> np.ndarray:
    """The label a stored triangle is wound outward from: the lower label of its pair
    (the higher one for a label's own face, whose lower side is the outside 0)."""
    return np.where(sides[:, 0] > 0, sides[:, 0], sides[:, 1])


def pocket_flips(ls: LabelSurfaces, near: np.ndarray) -> tuple[LabelSurfaces, int]:
    """(label surfaces, flips made): the sliver pockets at the triple lines filled.

    Two faces ``f1 = (p, q, r)``, ``f2 = (q, p, o)`` of one side pair ``(s, b)`` whose
    flipped diagonal ``r-o`` makes a face ``g = (r, o, p or q)`` that already exists with
    the side pair ``(s, a)`` (``a`` neither ``s`` nor ``b``) bound, with ``g``, a
    tetrahedron ``p q r o`` of region ``s`` (often the outside) three of whose faces are
    the labels': a sub-voxel gap between two labels next to the line where they meet.
    Smoothed, it is a few hundredths of a voxel thin and folds inside out, the faces of
    ``a`` and ``b`` crossing where they share a corner, and no moving of points separates
    them for long (the pocket's four corners are all on the labels' junctions).  The flip
    gives the pocket to ``b``: ``b``'s faces become ``g`` (now shared by ``a`` and ``b``)
    and ``(r, o, q or p)``, ``a``'s surface is unchanged, every label stays closed and
    manifold, and a volume changes by the pocket's (tiny) volume.  Only pairs with a face
    in ``near`` (the triangles of crossing pairs) are flipped, each face once."""
    from ..kernels import topology
    from ..kernels.cells import keys_fit, tri_keys

    T, sides = ls.triangles, ls.sides
    cand = unique_sorted(np.asarray(near, np.int64))
    if not len(cand) or not keys_fit(int(T.max(initial=0)) + 1):
        return ls, 0
    info = topology.edge_info(T)
    pk = sides[:, 0] * (int(sides.max()) + 1) + sides[:, 1]
    # the half-edges of every edge, grouped; the partner of a half-edge: the other one of its edge
    # with the same side pair (a patch's interior or a patch-border edge of two same-pair faces)
    e_sorted, he_order = topology.sort_with_order(info.halfedge_edge)
    start = np.searchsorted(e_sorted, np.arange(len(info.edges)))
    he = (3 * cand[:, None] + np.arange(3)).ravel()          # the candidates' half-edges
    t1 = he // 3
    k = he % 3
    p, q, r = T[t1, k], T[t1, (k + 1) % 3], T[t1, (k + 2) % 3]
    e = info.halfedge_edge[he]
    width = int(info.counts.max())
    partner = np.full(len(he), -1)
    n_same = np.zeros(len(he), np.int64)
    for j in range(width):  # loop over the edge's half-edges (2-4)
        idx = start[e] + j
        ok = j < info.counts[e]
        other = he_order[np.minimum(idx, len(he_order) - 1)]
        t2 = other // 3
        hit = ok & (t2 != t1) & (pk[t2] == pk[t1])
        partner[hit] = t2[hit]
        n_same += hit
    good = n_same == 1
    he, t1, p, q, r, t2 = he[good], t1[good], p[good], q[good], r[good], partner[good]
    o = T[t2].sum(axis=1) - p - q                              # f2's vertex off the edge
    keys = tri_keys(T[:, 0], T[:, 1], T[:, 2])
    kord = np.argsort(keys)
    ks = keys[kord]

    def find(a, b, c):
        kk = tri_keys(a, b, c)
        i = np.minimum(np.searchsorted(ks, kk), len(ks) - 1)
        return np.where(ks[i] == kk, kord[i], -1)

    g1, g2 = find(r, p, o), find(r, o, q)                  # the flipped faces, if they exist
    # exactly one of them exists, and its pair shares exactly one label with f's pair
    g = np.where(g1 >= 0, g1, g2)
    one = (g1 >= 0) ^ (g2 >= 0)
    fs, gs = sides[t1], sides[np.maximum(g, 0)]
    common = (fs[:, :, None] == gs[:, None, :])
    n_common = common.sum(axis=(1, 2))
    ok = one & (n_common == 1) & (o != r)
    s_lab = np.where(common.any(axis=2)[:, 0], fs[:, 0], fs[:, 1])
    b_lab = fs.sum(axis=1) - s_lab
    a_lab = gs.sum(axis=1) - s_lab
    ok &= (a_lab != b_lab) & (b_lab > 0) & (a_lab > 0)
    # the new diagonal r-o must not be an edge of b's surface already (b would turn non-manifold)
    ro = np.sort(np.stack([r, o], axis=1), axis=1)
    ekey = info.edges[:, 0] * (int(T.max()) + 1) + info.edges[:, 1]
    ei = np.searchsorted(ekey, ro[:, 0] * (int(T.max()) + 1) + ro[:, 1])
    ei = np.minimum(ei, len(ekey) - 1)
    has_edge = ekey[ei] == ro[:, 0] * (int(T.max()) + 1) + ro[:, 1]
    # faces on edge r-o that are b's
    for j in range(width):  # loop over the edge's half-edges (2-4)
        idx = np.minimum(start[ei] + j, len(he_order) - 1)
        tj = he_order[idx] // 3
        ok &= ~(has_edge & (j < info.counts[ei]) & (sides[tj] == b_lab[:, None]).any(axis=1))
    sel = np.flatnonzero(ok)
    if not len(sel):
        return ls, 0
    # each face in one flip at most (a flip's three faces: f1, f2, g)
    used = np.zeros(len(T), bool)
    T2, S2 = T.copy(), sides.copy()
    wl = _winding_label(sides)
    made = []
    for i in sel:  # loop over the flips found (a few, next to crossing pairs)
        f1, f2, gi = int(t1[i]), int(t2[i]), int(g[i])
        if used[[f1, f2, gi]].any():
            continue
        used[[f1, f2, gi]] = True
        pi, qi, ri, oi = int(p[i]), int(q[i]), int(r[i]), int(o[i])
        # the flip in f's winding: (r, p, o) and (r, o, q); f wound outward from wl[f1]
        new_g, new_h = ((ri, pi, oi), (ri, oi, qi)) if g1[i] >= 0 else ((ri, oi, qi), (ri, pi, oi))
        a, b = int(a_lab[i]), int(b_lab[i])
        if wl[f1] != b:
            new_g = new_g[::-1]                                # outward from b
        if min(a, b) != b:
            new_g = new_g[::-1]                                # stored as the lower label winds it
        T2[gi] = new_g
        S2[gi] = (min(a, b), max(a, b))
        T2[f1] = new_h
        S2[f1] = sides[f1]
        made.append(f2)
    keep = np.ones(len(T), bool)
    keep[made] = False                                         # f2 of every flip made
    out = LabelSurfaces(T2[keep], S2[keep], ls.labels, int((S2[keep, 0] > 0).sum()))
    return out, len(made)


def untangle(points: np.ndarray, ls: LabelSurfaces) -> tuple[np.ndarray, int, int]:
    """(points, crossing pairs found, points moved): :func:`separate_labels` by smoothing
    alone (the triangles kept)."""
    P, _, found, moved, _ = separate_labels(points, ls, flips=False)
    return P, found, moved


def separate_labels(points: np.ndarray, ls: LabelSurfaces, flips: bool = True
                    ) -> tuple[np.ndarray, LabelSurfaces, int, int, int]:
    """(points, label surfaces, crossing pairs found, points moved, pockets flipped): where
    the labels' faces cross (each label smoothed on its own folds the thin slivers next to
    a triple line), the sliver pockets between them are first filled (:func:`pocket_flips`),
    then the points of the crossing triangles and their neighbours move halfway to the
    mean of their neighbours, round by round (pockets flipped again before each), until
    nothing crosses.  Shared faces stay shared (they are the same vertices).  MeshError
    when ``UNTANGLE_ROUNDS`` rounds do not suffice."""
    T = ls.triangles
    pairs = _crossings(points, T, ls.sides)
    found = len(pairs)
    if not found:
        return points, ls, 0, 0, 0
    n = len(points)
    P = np.array(points, np.float64, copy=True)
    moved = np.zeros(n, bool)
    flipped = 0
    A = None
    best, stalled = len(pairs), 0
    for _ in range(UNTANGLE_ROUNDS):
        if flips:
            ls, k = pocket_flips(ls, pairs.ravel())
            if k:
                flipped += k
                A = None
                pairs = _crossings(P, ls.triangles, ls.sides)
                if not len(pairs):
                    return P, ls, found, int(moved.sum()), flipped
        T = ls.triangles
        if A is None:
            A, deg = _adjacency(T, n)
        seed = np.zeros(n)
        seed[T[pairs.ravel()].ravel()] = 1.0
        ring = (seed > 0) | (A @ seed > 0)
        P[ring] = 0.5 * P[ring] + 0.5 * (A @ P)[ring] / deg[ring, None]
        moved |= ring
        pairs = _crossings(P, T, ls.sides)
        if not len(pairs):
            return P, ls, found, int(moved.sum()), flipped
        stalled = 0 if len(pairs) < best else stalled + 1
        best = min(best, len(pairs))
        if stalled >= 2:  # two rounds without fewer crossings: a fold smoothing does not undo
            break
    how = "pocket flips and local smoothing" if flips else "local smoothing"
    raise MeshError(f"the labels' surfaces cross each other ({found} pairs of triangles) and {how} "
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
        comp_patches = [unique_sorted(patch[mine[lab == c]]).tolist() for c in range(n_comp)]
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
    points, ls, crossed, moved, flipped = separate_labels(s.points, ls)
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
    changed = ([f"{moved + moved_near} points smoothed locally"] if moved + moved_near else []) + (
        [f"{flipped} sliver pocket(s) between two labels given to one of them (an edge flip each)"]
        if flipped else [])
    kept = ("the surface is kept exactly" if not why else
            "the surface is kept except " + " and ".join(changed) + " where " + " and ".join(why))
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
