"""Mesh validation: the facts ``info`` reports and the requirements ``check``,
every command's input check and every output check use.

Requirement names (``cardiomesh check --require``):

finite, nonempty, no_degenerate, no_duplicate_cells, no_coincident_vertices,
manifold, oriented, outward, no_self_intersections, closed, tags, no_inverted,
conforming, tagged, no_islands.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from .kernels import topology
from .errors import InputError, MeshError
from .kernels.cells import (HEX_FACES, TET_FACES, decode_keys, hex_faces, in_sorted, keys_fit, quad_keys,
                            tet_face_groups, tri_keys, unique_rows)
from .mesh import Surface, VolumeMesh

DEFAULT_CHECK = ("nonempty", "finite", "no_degenerate", "no_duplicate_cells", "no_coincident_vertices",
                 "manifold", "oriented", "outward", "no_self_intersections", "no_inverted")

ALL_REQUIREMENTS = DEFAULT_CHECK + ("closed", "tags", "conforming", "tagged", "no_islands")

#: ``no_islands``: a connected component with less than this fraction of the largest
#: component's area is a tiny disconnected island (segmentation voxel noise)
ISLAND_AREA_FRACTION = 0.01

#: ``SurfaceFacts.likely_open``: points − triangles/2 above this guess a surface open
LIKELY_OPEN = 64

#: a heart-sized mesh whose bounding-box diagonal is below this is probably in metres
METRES_DIAGONAL = 1.0


def coincident_vertex_groups(points: np.ndarray, rel_tol: float = 1e-9) -> np.ndarray:
    """Label per point: points closer than rel_tol × bbox diagonal share a label."""
    n = len(points)
    if n == 0:
        return np.zeros(0, np.int64)
    pts = _finite_rows(points, 0.0)
    diag = _bbox_diagonal(pts) or 1.0
    # exact shortcut (and no scipy import, ~0.5 s): two points closer than tol are closer
    # than tol along any unit direction, so if the points projected on one direction are
    # all more than tol apart in sorted order, there is no pair
    u = np.array([0.5773502691896258, 0.6172133998483676, 0.5345224838248488])
    tol = rel_tol * diag
    u = u / np.linalg.norm(u)
    # elementwise, not a matrix-vector product: that would start the BLAS threads, which
    # spin on (and compete with this process for) the cores after the call
    proj = pts[:, 0] * u[0]
    proj += pts[:, 1] * u[1]
    proj += pts[:, 2] * u[2]
    if not np.any(np.diff(np.sort(proj)) <= 2 * tol):
        # no two projections within 2 tol (every valid surface): the offset loop below
        # would stop at its first offset with no pair; the values' sort, without an
        # argsort, says so (~5x faster)
        return np.arange(n)
    # any sort order: every pair whose projections are within 2 tol is met below (the
    # offsets run until none is), so the pairs, and the groups, do not depend on ties
    order = np.argsort(proj)
    proj = proj[order]
    # candidates: points whose projections are within tol (2× margin for rounding);
    # their exact distances decide (offset by offset along the sorted order)
    pairs = []
    k = 1
    while k < n:
        if k > 64:  # many points share a projection (a pathological layout): use a KD-tree
            from scipy.spatial import cKDTree

            pairs = [cKDTree(pts).query_pairs(tol, output_type="ndarray")]
            break
        near = np.flatnonzero(proj[k:] - proj[:-k] <= 2 * tol)
        if near.size == 0:
            break
        d = np.linalg.norm(pts[order[near + k]] - pts[order[near]], axis=1)
        hit = near[d <= tol]
        if hit.size:
            pairs.append(np.stack([order[hit], order[hit + k]], 1))
        k += 1
    if not pairs:
        return np.arange(n)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = np.concatenate(pairs)
    g = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return labels


def _finite_rows(points: np.ndarray, fill: float | None = None) -> np.ndarray:
    """``points`` when every coordinate is finite (no copy: one flat test), else its
    finite rows (``fill=None``) or the points with the non-finite rows set to ``fill``."""
    if np.isfinite(points).all():
        return points
    finite = np.all(np.isfinite(points), axis=1)
    return points[finite] if fill is None else np.where(finite[:, None], points, fill)


def _bbox_diagonal(pts: np.ndarray) -> float:
    """``norm(pts.max(0) - pts.min(0))`` (the same bits), by columns
    (``topology.column_max``, ``column_min``)."""
    pts = np.asarray(pts)
    return float(np.linalg.norm(topology.column_max(pts) - topology.column_min(pts)))


def nonfinite_rows(points: np.ndarray) -> np.ndarray:
    """Ids of the points with a non-finite coordinate (one flat test when none)."""
    if np.isfinite(points).all():
        return np.zeros(0, np.int64)
    return np.flatnonzero(~np.all(np.isfinite(points), axis=1))


def _no_merge(labels: np.ndarray) -> bool:
    """Whether ``coincident_vertex_groups`` labels put every point in its own group
    (it returns ``arange(n)`` then)."""
    return bool(len(labels) == 0 or (labels[-1] == len(labels) - 1
                                     and np.array_equal(labels, np.arange(len(labels)))))


def degenerate_triangles(points: np.ndarray, tris: np.ndarray, rel_tol: float = 1e-12,
                         areas: np.ndarray | None = None) -> np.ndarray:
    """Indices of triangles with a repeated vertex or (relative) zero area
    (``areas``: ``topology.triangle_areas(points, tris)`` when the caller has them)."""
    if len(tris) == 0:
        return np.zeros(0, np.int64)
    rep = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
    with np.errstate(invalid="ignore"):
        if areas is None:
            areas = topology.triangle_areas(points, tris)
        pts = _finite_rows(points)
        diag = _bbox_diagonal(pts) if len(pts) else 1.0
        tiny = areas <= rel_tol * diag * diag
    return np.flatnonzero(rep | tiny)


def _sorted_columns(cells: np.ndarray) -> list[np.ndarray]:
    """The columns of a 3- or 4-wide integer array with each row sorted (a
    comparator network: no (m, k) sort, no temporaries of the full array)."""
    c = [np.ascontiguousarray(cells[:, j]) for j in range(cells.shape[1])]
    net = [(0, 1), (1, 2), (0, 1)] if len(c) == 3 else [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)]
    for i, j in net:
        c[i], c[j] = np.minimum(c[i], c[j]), np.maximum(c[i], c[j])
    return c


def _may_have_duplicates(cells: np.ndarray) -> bool:
    """False when no two cells of ``cells`` (3 or 4 ids < 2**21 each) have the same
    vertex set, from one in-place sort of one 64-bit key per cell: the packed sorted
    ids of a triangle (exact), or a tetrahedron's three smallest ids packed and mixed
    with the fourth (equal tets give equal keys; two different tets sharing a key,
    ~T²/2**65, only send the caller to its exact path).  Built by blocks, no argsort:
    the passing case (every checked mesh) costs one sort of T keys, ~5x less than
    the exact path's stable argsort."""
    from .kernels.cells import KEY_BITS, KEY_CHUNK, sort4

    m, k = cells.shape
    key = np.empty(m, np.uint64 if k == 4 else np.int64)
    for lo in range(0, m, KEY_CHUNK):
        c = np.ascontiguousarray(cells[lo:lo + KEY_CHUNK].T).astype(np.int64)
        if k == 3:
            key[lo:lo + KEY_CHUNK] = tri_keys(c[0], c[1], c[2])
            continue
        a, b, cc, d = sort4(*c)
        a <<= 2 * KEY_BITS
        b <<= KEY_BITS
        a |= b
        a |= cc
        h = a.view(np.uint64)
        h *= np.uint64(0x9E3779B97F4A7C15)
        h ^= d.view(np.uint64)
        h ^= h >> np.uint64(31)
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(29)
        key[lo:lo + KEY_CHUNK] = h
    key.sort()
    return bool(np.any(key[1:] == key[:-1]))


def duplicate_cells(cells: np.ndarray) -> np.ndarray:
    """Indices of cells that repeat an earlier cell (same vertex set)."""
    if len(cells) == 0:
        return np.zeros(0, np.int64)
    cells = np.asarray(cells)
    k = cells.shape[1]
    if k in (3, 4) and cells.dtype.kind in "iu" and int(cells.min()) >= 0 and int(cells.max()) < 2 ** 21:
        if not _may_have_duplicates(cells):
            return np.zeros(0, np.int64)
        # three sorted ids packed 21 bits each into one int64 (+ the fourth as a second
        # key): one stable 1-D sort instead of np.unique(axis=0) (~10x faster);
        # stable, so the first occurrence of each cell is kept, as np.unique's
        c = [x.astype(np.int64) for x in _sorted_columns(cells)]
        key = (c[0] << 42) | (c[1] << 21) | c[2]
        order = np.argsort(key, kind="stable")
        sk = key[order]
        same = sk[1:] == sk[:-1]
        if k == 4 and same.any():
            # only the cells whose first three ids repeat: order them by the fourth too
            cand = np.flatnonzero(np.r_[same, False] | np.r_[False, same])
            sub = order[cand]
            sub = sub[np.lexsort((sub, c[3][sub], key[sub]))]
            dup_sub = (key[sub][1:] == key[sub][:-1]) & (c[3][sub][1:] == c[3][sub][:-1])
            return np.sort(sub[1:][dup_sub])
        return np.sort(order[1:][same])
    key = np.sort(cells, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    dup = np.ones(len(cells), bool)
    dup[first] = False
    return np.flatnonzero(dup)


def self_intersections(points: np.ndarray, tris: np.ndarray, labels: np.ndarray | None = None,
                       degenerate: np.ndarray | None = None, groups: np.ndarray | None = None) -> np.ndarray:
    """Pairs of triangles that intersect other than at shared vertices/edges.
    ``labels``: ``coincident_vertex_groups(points)`` and ``degenerate``:
    ``degenerate_triangles(points, tris)`` when the caller has them.

    ``groups``: (m,) 1, 2 or 3 per triangle: only the pairs whose groups OR to 3 (a
    triangle in group 3, or one in each of groups 1 and 2) are tested and reported,
    exactly those of the whole test (``kernels.intersect.ALL_PAIRS``): the crossings
    an operation that changed only the group-3 triangles can have created."""
    from .kernels.intersect import self_intersecting_pairs

    # coincident vertices under distinct ids touch, they do not cross: test on merged ids
    labels = coincident_vertex_groups(points) if labels is None else labels
    if _no_merge(labels):  # the usual case: no unique, no second degeneracy test
        first, merged = slice(None), np.asarray(tris, np.int64)
        bad = degenerate_triangles(points, merged) if degenerate is None else degenerate
    else:
        _, first, inv = np.unique(labels, return_index=True, return_inverse=True)
        merged = inv[np.asarray(tris, np.int64)]
        bad = degenerate_triangles(points[first], merged)
    if len(bad) == 0:  # the usual case: the test on all the triangles, no copies
        return self_intersecting_pairs(points[first], merged, groups=groups)
    keep = np.ones(len(merged), bool)
    keep[bad] = False  # zero-area cells are reported separately
    ids = np.flatnonzero(keep)
    sub_groups = None if groups is None else np.asarray(groups, np.uint8)[keep]
    pairs = self_intersecting_pairs(points[first], merged[keep], groups=sub_groups)
    return ids[pairs] if len(pairs) else pairs


def has_boundary_edges(tris: np.ndarray) -> bool:
    """Whether some edge is used by exactly one triangle (``edge_info(tris).counts == 1``),
    from one sort of the edge keys: ~10x faster than the full edge table, for the
    closed checks that pass (the failure message still counts edges and rings)."""
    if len(tris) == 0:
        return False
    key = np.sort(topology.edge_keys(tris)[0])
    same = key[1:] == key[:-1]
    single = np.ones(key.size, bool)
    single[1:] &= ~same
    single[:-1] &= ~same
    return bool(single.any())


#: facts that depend on the triangles only (the rest depend on the points too)
TOPOLOGY_FACTS = ("edges", "duplicates", "components", "closed", "watertight")


def _digest(a: np.ndarray) -> tuple:
    import hashlib

    a = np.ascontiguousarray(a)
    # sha256: ~1.5x faster here than blake2b (the CPU's SHA instructions)
    return (a.shape, a.dtype.str, hashlib.sha256(memoryview(a).cast("B")).digest())


#: from this many bytes the two digests of ``SurfaceFacts.of`` run side by side (hashlib
#: releases the GIL): the triangles in a thread, the points here
DIGEST_THREAD_BYTES = 4 << 20


def _digest_pair(a: np.ndarray, b: np.ndarray) -> tuple:
    """(``_digest(a)``, ``_digest(b)``), the first in a thread when both are large."""
    if min(np.asarray(a).nbytes, np.asarray(b).nbytes) < DIGEST_THREAD_BYTES:
        return _digest(a), _digest(b)
    import threading

    out = []
    th = threading.Thread(target=lambda: out.append(_digest(a)))
    th.start()
    try:
        db = _digest(b)
    finally:
        th.join()
    return (out[0] if out else _digest(a)), db


class SurfaceFacts:
    """Lazily computed facts about a surface (each computed once).

    Facts are remembered for the surfaces that are alive (a command's input), keyed by
    a digest of their triangles and points: the output of an operation that keeps the
    triangles (tag simple-array, constant, connectivity, extend, size, thickness, ...)
    reuses the input's edge table, components and closedness, and, when it keeps the
    points too, its orientation, volumes and self-intersections, instead of computing
    them again.  A digest, not the array's identity, so an array changed in place is
    never mistaken for the one the facts were computed on."""

    _known: list = []  # (weakref to the surface, triangles digest, points digest, its facts' cache)

    def __init__(self, s: Surface):
        self.s = s
        self._cache: dict = {}

    @classmethod
    def of(cls, s: Surface) -> "SurfaceFacts":
        """Facts for ``s``, seeded with what is known for a live surface with the same
        triangles (and points)."""
        import weakref

        tri_key, pts_key = _digest_pair(s.triangles, s.points)
        facts = cls(s)
        facts.__dict__["_keys"] = (tri_key, pts_key)
        alive = []
        for ref, tk, pk, cache in cls._known:
            if ref() is None:
                continue
            alive.append((ref, tk, pk, cache))
            if tk == tri_key:
                for k in (list(cache) if pk == pts_key else TOPOLOGY_FACTS):
                    if k in cache and k not in facts._cache:
                        facts._cache[k] = cache[k]
        try:  # the cache, not the facts: they hold the surface, which must be free to go
            alive.append((weakref.ref(s), tri_key, pts_key, facts._cache))
        except TypeError:
            pass
        cls._known[:] = alive[-8:]
        return facts

    def _get(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    @property
    def nonfinite(self) -> np.ndarray:
        return self._get("nonfinite", lambda: nonfinite_rows(self.s.points))

    @property
    def edges(self) -> topology.EdgeInfo:
        return self._get("edges", lambda: topology.edge_info(self.s.triangles))

    @property
    def degenerate(self) -> np.ndarray:
        return self._get("degenerate", lambda: degenerate_triangles(self.s.points, self.s.triangles,
                                                                    areas=self.triangle_areas))

    @property
    def triangle_areas(self) -> np.ndarray:
        def f():
            with np.errstate(invalid="ignore"):
                return topology.triangle_areas(self.s.points, self.s.triangles)
        return self._get("areas", f)

    def areas_from(self, other: "SurfaceFacts", changed: np.ndarray) -> None:
        """Seed this surface's triangle areas from ``other``'s (same triangles) where the
        triangles are not ``changed`` (a mask: those with a moved point), computing only
        the changed ones: each area is its triangle's own arithmetic, so the same bits."""
        if "areas" in self._cache or "areas" not in other._cache:
            return
        if not np.array_equal(other.s.triangles.shape, self.s.triangles.shape):
            return
        idx = np.flatnonzero(changed)
        a = other._cache["areas"].copy()
        with np.errstate(invalid="ignore"):
            a[idx] = topology.triangle_areas(self.s.points, np.asarray(self.s.triangles)[idx])
        self._cache["areas"] = a

    @property
    def duplicates(self) -> np.ndarray:
        return self._get("duplicates", lambda: duplicate_cells(self.s.triangles))

    @property
    def vertex_groups(self) -> np.ndarray:
        """``coincident_vertex_groups`` of all the points."""
        return self._get("groups", lambda: coincident_vertex_groups(self.s.points))

    @property
    def coincident(self) -> int:
        def f():
            if _no_merge(self.vertex_groups):  # no two points close: none among the used
                return 0
            # the used points (sorted, as np.unique of the triangles, by one bincount)
            used = np.flatnonzero(np.bincount(np.asarray(self.s.triangles).ravel(), minlength=self.s.n_points))
            lab = coincident_vertex_groups(self.s.points[used])
            return int(len(used) - len(topology.unique_sorted(lab)))
        return self._get("coincident", f)

    @property
    def components(self) -> tuple[int, np.ndarray]:
        return self._get("components", lambda: topology.triangle_components(self.s.n_points, self.s.triangles))

    @property
    def watertight(self) -> bool:
        """Closed, manifold and consistently oriented: every edge in exactly two triangles,
        traversed once each way (``topology.is_watertight``: one sort, ~3x cheaper than
        the edge table, which the checks then need only when this is False)."""
        def f():
            if "edges" in self._cache or self.likely_open:
                e = self.edges
                return bool(self.s.n_cells > 0 and (e.counts == 2).all() and not e.inconsistent.any())
            return topology.is_watertight(self.s.triangles)
        return self._get("watertight", f)

    @property
    def likely_open(self) -> bool:
        """A guess, from the counts alone, that the surface has boundary edges: which way
        :attr:`watertight` is computed (the answer is the same either way).  A closed
        manifold surface has V − T/2 = 2c − 2g (c components, genus g: at most 2 per
        component), an open one V − T/2 = χ + b/2 (b boundary edges): V − T/2 above
        ``LIKELY_OPEN`` (a rim of more than ~2 × that many edges, a cut-open ventricle
        or atrium) says open.  An open surface's every check needs the edge table, so it
        is built first, without the watertight sort that would only fail (connect
        surfaces at 1M triangles: 0.05 s of its input checks); a surface with unused
        points or many closed components can be guessed open too, and only pays the
        edge table instead of that sort."""
        return self.s.n_points - self.s.n_cells / 2 > LIKELY_OPEN

    @property
    def closed(self) -> bool:
        if self._cache.get("watertight"):
            return True
        if "edges" in self._cache:
            return int((self.edges.counts == 1).sum()) == 0 and self.s.n_cells > 0
        return self._get("closed", lambda: self.s.n_cells > 0 and not has_boundary_edges(self.s.triangles))

    @property
    def signed_volume(self) -> float:
        return self._get("volume", lambda: topology.signed_volume(self.s.points, self.s.triangles))

    @property
    def component_volumes(self) -> np.ndarray:
        def f():
            n, lab = self.components
            return topology.component_signed_volumes(self.s.points, self.s.triangles, lab, n)
        return self._get("cvol", f)

    @property
    def misoriented_components(self) -> np.ndarray:
        """Closed components whose orientation is not outward from the material:
        positive signed volume expected, negative when nested inside an odd
        number of other closed components (a cavity or a shell's inner wall)."""
        def f():
            if self.watertight:   # every component closed, and a ray counts its winding numbers
                return misoriented_components(self.s.points, self.s.triangles, None, self.components,
                                              watertight=True)
            return misoriented_components(self.s.points, self.s.triangles, self.edges, self.components)
        return self._get("misoriented", f)

    @property
    def self_intersections(self) -> np.ndarray:
        """The crossing pairs: of the whole surface, or, for a surface given
        :meth:`limit_self_intersections`, those its groups ask about."""
        groups = self.si_groups
        if groups is None:
            return self._get("si", lambda: self_intersections(self.s.points, self.s.triangles, self.vertex_groups,
                                                              self.degenerate))
        return self._get(("si", _digest(groups)), lambda: self_intersections(
            self.s.points, self.s.triangles, self.vertex_groups, self.degenerate, groups))

    def limit_self_intersections(self, groups: np.ndarray) -> "SurfaceFacts":
        """Make this surface's self-intersection test proportional to what made it:
        ``groups`` (1, 2 or 3 per triangle, see :func:`self_intersections`) marks the
        triangles an operation changed (3) and the parts it kept (1, and 2 for a second
        input whose crossings with the first are asked too); a crossing inside a kept
        part is that input's.  The limit belongs to this surface object (the output the
        operation returns, checked before it is saved) while its triangles and points
        are unchanged: a copy, a file read back, ``cardiomesh check`` test the whole
        surface.  The answer is cached with the groups, so another surface with the same
        points, triangles and limit (the output of the guard's tested surface) finds it."""
        g = np.asarray(groups, np.uint8)
        if g.shape != (self.s.n_cells,) or not np.isin(g, (1, 2, 3)).all():
            raise ValueError("groups: one value 1, 2 or 3 per triangle")
        object.__setattr__(self.s, "_si_limit", (self._digests(), g))
        return self

    def _digests(self) -> tuple:
        if "_keys" not in self.__dict__:
            self.__dict__["_keys"] = (_digest(self.s.triangles), _digest(self.s.points))
        return self.__dict__["_keys"]

    @property
    def si_groups(self) -> np.ndarray | None:
        """The groups given to :meth:`limit_self_intersections` for this surface object
        (None: the whole surface, also once its points or triangles changed)."""
        lim = getattr(self.s, "_si_limit", None)
        if lim is None:
            return None
        if lim[0] != self._digests():
            return None
        return lim[1]

    @property
    def component_areas(self) -> np.ndarray:
        def f():
            n, lab = self.components
            return np.bincount(lab, weights=self.triangle_areas, minlength=n)
        return self._get("careas", f)


def closed_components(tris, edges: topology.EdgeInfo, components) -> np.ndarray:
    """(n components,) bool: the component has no boundary edge."""
    n, lab = components
    closed = np.ones(n, bool)
    if (edges.counts == 1).any():
        bt = np.repeat(np.arange(len(tris)), 3)[edges.counts[edges.halfedge_edge] == 1]
        closed[topology.unique_sorted(lab[bt])] = False
    return closed


def misoriented_components(points, tris, edges: topology.EdgeInfo | None = None, components=None, *,
                           watertight: bool = False) -> np.ndarray:
    """Ids of closed components oriented against the nesting rule (see SurfaceFacts).
    ``watertight``: the caller knows every edge is in two triangles, once each way
    (``topology.is_watertight``): every component is closed, no edge table is needed."""
    n, lab = components or topology.triangle_components(len(points), tris)
    if watertight:
        closed = np.ones(n, bool)
    else:
        edges = edges or topology.edge_info(tris)
        closed = closed_components(tris, edges, (n, lab))
        # closed components of a manifold, consistently oriented surface: their winding
        # numbers are ray counts
        watertight = not (edges.counts > 2).any() and not edges.inconsistent.any()
    vols = topology.component_signed_volumes(points, tris, lab, n)
    depth = (topology.nesting_depths(points, tris, lab, n, closed, watertight=watertight) if closed.sum() > 1
             else np.zeros(n, np.int64))
    expected = np.where(depth % 2 == 0, 1.0, -1.0)
    return np.flatnonzero(closed & (np.sign(vols) != expected))


def _fmt_ids(ids, k: int = 5) -> str:
    ids = [int(i) for i in np.asarray(ids).reshape(-1)[:k]]
    return ", ".join(map(str, ids))


#: requirements that read no fact but the non-finite points (one flat test): a check of
#: only these needs no digest of the surface to find known facts (0.02-0.04 s at 1M)
POINTS_ONLY = frozenset({"finite", "nonempty"})


def surface_failures(s: Surface, requirements, facts: SurfaceFacts | None = None) -> list[str]:
    reqs = list(dict.fromkeys(requirements))
    f = facts or (SurfaceFacts(s) if POINTS_ONLY.issuperset(reqs) else SurfaceFacts.of(s))
    out = []
    if s.n_cells == 0:
        return ["mesh has no cells"]
    if "finite" in reqs and f.nonfinite.size:
        out.append(f"non-finite coordinates at {f.nonfinite.size} vertices (ids {_fmt_ids(f.nonfinite)})")
        return out  # geometry checks are meaningless with NaN/inf points
    finite_ok = f.nonfinite.size == 0
    # the non-manifold edges only for the requirements that use them ("finite" alone, as
    # every output check asks, costs no edge table: 0.6-0.8 s at 1M triangles)
    uses_edges = {"manifold", "outward", "no_self_intersections"} & set(reqs)
    if "no_degenerate" in reqs and f.degenerate.size:
        out.append(f"{f.degenerate.size} degenerate (zero-area) triangles (ids {_fmt_ids(f.degenerate)})")
    if "no_duplicate_cells" in reqs and f.duplicates.size:
        out.append(f"{f.duplicates.size} duplicate triangles (ids {_fmt_ids(f.duplicates)})")
    if "no_coincident_vertices" in reqs and f.coincident:
        out.append(f"{f.coincident} coincident vertices (repair merges them)")
    # a watertight surface (one sort: every edge in two triangles, once each way) is
    # manifold, consistently oriented and closed: no edge table
    wt = bool(uses_edges or "oriented" in reqs) and f.watertight
    nm = f.edges.nonmanifold if uses_edges and not wt else np.zeros((0, 2), np.int64)
    if "manifold" in reqs and len(nm):
        e = nm[0]
        out.append(f"{len(nm)} non-manifold edges (shared by more than two triangles), e.g. vertices {int(e[0])}-{int(e[1])}")
    if "oriented" in reqs and not wt and f.edges.inconsistent.any():
        out.append(f"inconsistent orientation: {int(f.edges.inconsistent.sum())} edges traversed twice in the same direction")
    if "closed" in reqs and not f.closed:
        nb = int((f.edges.counts == 1).sum())
        out.append(f"surface not closed: {nb} boundary edges in {len(topology.boundary_loops(s.triangles, f.edges))} boundary rings")
    if "outward" in reqs and finite_ok and (wt or (not f.edges.inconsistent.any() and len(nm) == 0)):
        bad = f.misoriented_components
        if len(bad):
            vols = f.component_volumes[bad]
            n_closed = int(closed_components(s.triangles, f.edges, f.components).sum())
            out.append(f"inward-oriented normals: signed volume {float(vols.sum()):.6g} "
                       f"in {len(bad)} of {n_closed} closed component(s) (repair flips them outward)")
    if "no_islands" in reqs and finite_ok:
        ca = f.component_areas
        tiny = ca < ISLAND_AREA_FRACTION * ca.max()
        if tiny.any():
            out.append(f"{int(tiny.sum())} tiny disconnected islands (components under "
                       f"{100 * ISLAND_AREA_FRACTION:g}% of the largest one's area, {float(ca[tiny].sum()):.3g} in all)")
    if "tags" in reqs and not s.has_tags:
        out.append("no tags: no CellEntityIds (or tag, gmsh:physical, medit:ref...) cell array")
    if "no_self_intersections" in reqs and finite_ok and len(nm) == 0:
        si = f.self_intersections
        if len(si):
            out.append(f"self-intersecting: {len(si)} pairs of triangles cross (e.g. triangles {int(si[0, 0])} and {int(si[0, 1])})")
    return out


def volume_failures(m: VolumeMesh, requirements, volumes: np.ndarray | None = None,
                    diagonal: float | None = None) -> list[str]:
    """Unmet requirements of a volume mesh.  ``volumes``: the tets' signed volumes
    (``topology.tet_volumes``) and ``diagonal``: ``m.diagonal()``, when the caller has
    them already."""
    out = []
    reqs = list(dict.fromkeys(requirements))
    if m.n_cells == 0:
        return ["mesh has no volume cells"]
    bad = np.flatnonzero(~np.all(np.isfinite(m.points), axis=1))
    if "finite" in reqs and bad.size:
        return [f"non-finite coordinates at {bad.size} vertices (ids {_fmt_ids(bad)})"]
    if "no_inverted" in reqs or "no_degenerate" in reqs:
        if m.cell_type == "tetra":
            vol = topology.tet_volumes(m.points, m.cells) if volumes is None else volumes
            scale = max(m.diagonal() if diagonal is None else diagonal, 1e-300) ** 3
            inv = np.flatnonzero(vol < 0)
            zero = np.flatnonzero(np.abs(vol) <= 1e-15 * scale)
            if "no_inverted" in reqs and inv.size:
                out.append(f"{inv.size} inverted tetrahedra (negative volume; ids {_fmt_ids(inv)}; repair reorders them)")
            if "no_degenerate" in reqs and zero.size:
                out.append(f"{zero.size} zero-volume tetrahedra (ids {_fmt_ids(zero)})")
        else:
            from .kernels.quality import hex_scaled_jacobian

            sj = hex_scaled_jacobian(m.points, m.cells)
            inv = np.flatnonzero(sj <= 0)
            if inv.size:
                out.append(f"{inv.size} hexahedra with a non-positive scaled Jacobian (ids {_fmt_ids(inv)})")
    if "no_duplicate_cells" in reqs:
        d = duplicate_cells(m.cells)
        if d.size:
            out.append(f"{d.size} duplicate volume cells (ids {_fmt_ids(d)})")
    if "conforming" in reqs:
        out.extend(conformity_problems(m))
    if ("tags" in reqs or "tagged" in reqs) and m.volume_tags is None:
        out.append("no volume tags (CellEntityIds)")
    if "tagged" in reqs and m.n_faces and m.face_tags is None:
        out.append("boundary faces have no tags")
    return out


def tet_face_counts(m: VolumeMesh) -> tuple[int, int]:
    """(faces used by exactly one tetrahedron, faces used by more than two): from the
    face groups the output checks share (``kernels.cells.tet_face_groups``, one sort)."""
    if keys_fit(m.n_points):
        _, counts = tet_face_groups(m)
        return int((counts == 1).sum()), int((counts > 2).sum())
    bf, over = topology.tet_boundary_faces(m.cells)
    return int(len(bf)), int(over.size)


def nonconforming_faces(m: VolumeMesh) -> int:
    return tet_face_counts(m)[1]


# ----------------------------------------------------------------- volume conformity

def _conformity_by_rows(cell_faces: np.ndarray, boundary: np.ndarray | None, cells: tuple[str, str],
                        faces: str, hanging: bool) -> list[str]:
    """The conformity checks by sorting rows (any vertex ids; the packed-key paths
    report the same): faces of the cells shared by more than two cells; with
    ``hanging``, open edges of the cells' boundary (hanging nodes; an edge in more
    than two boundary faces is a pinch, legal); boundary faces that are no face of a
    cell.  ``cells`` = (plural, singular) for the messages."""
    out = []
    cf = np.sort(cell_faces, axis=1)
    n_cf, inv, first = unique_rows(cf)
    counts = np.bincount(inv, minlength=n_cf)
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two {cells[0]}")
    bnd = cf[first[counts == 1]]
    if hanging and len(bnd):
        info = topology.edge_info(bnd)
        if (info.counts == 1).any():
            out.append(f"hanging nodes: the boundary of the {cells[0]} has {int((info.counts == 1).sum())} open edges")
    if boundary is not None:
        n_all, inv2, _ = unique_rows(np.concatenate([cf, np.sort(boundary, axis=1)]))
        is_face = np.zeros(n_all, bool)
        is_face[inv2[:len(cf)]] = True
        orphan = ~is_face[inv2[len(cf):]]
        if orphan.any():
            out.append(f"{int(orphan.sum())} {faces} are not a face of any {cells[1]}")
    return out


def _hex_mesh_problems_keyed(mesh: VolumeMesh) -> list[str] | None:
    """``hex_mesh_problems`` by one argsort of packed int64 face keys (vertex ids
    < 2**21).  None when two different faces share their three smallest vertices
    (then the exact row sort decides)."""
    h = np.ascontiguousarray(mesh.cells.T)
    kd = [quad_keys(*(h[v] for v in face)) for face in HEX_FACES]
    key = np.concatenate([k for k, _ in kd])
    dd = np.concatenate([d for _, d in kd])
    del kd
    order = np.argsort(key)
    key, dd = key[order], dd[order]
    del order
    first = np.empty(len(key), bool)
    first[0] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    if np.any((dd[1:] != dd[:-1]) & ~first[1:]):
        return None
    starts = np.flatnonzero(first)
    counts = np.diff(np.append(starts, len(key)))
    u, ud = key[starts], dd[starts]
    out = []
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two hexahedra")
    if mesh.n_faces:
        q = mesh.faces
        qk, qd = quad_keys(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        i = np.searchsorted(u, qk)
        i[i == len(u)] = 0
        orphan = ~((u[i] == qk) & (ud[i] == qd))
        if orphan.any():
            out.append(f"{int(orphan.sum())} boundary quads are not a face of any hexahedron")
    return out


def hex_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a hexahedral mesh: every face shared by at most two hexes,
    faces shared by two traversed in opposite directions, and every boundary quad
    a face of some hexahedron."""
    if keys_fit(mesh.n_points):
        out = _hex_mesh_problems_keyed(mesh)
        if out is not None:
            return out
    return _conformity_by_rows(hex_faces(mesh.cells), mesh.faces if mesh.n_faces else None,
                               ("hexahedra", "hexahedron"), "boundary quads", hanging=False)


def _tet_mesh_problems_keyed(mesh: VolumeMesh) -> list[str]:
    """``tet_mesh_problems`` by one sort of packed int64 face keys (same checks)."""
    out = []
    u, counts = tet_face_groups(mesh)
    if (counts > 2).any():
        out.append(f"non-conforming: {int((counts > 2).sum())} faces shared by more than two tetrahedra")
    bnd = u[counts == 1]
    if len(bnd):
        info = topology.edge_info(decode_keys(bnd))
        if (info.counts == 1).any():
            out.append(f"hanging nodes: the boundary of the tetrahedra has {int((info.counts == 1).sum())} open edges")
    if mesh.n_faces:
        f = mesh.faces
        orphan = ~in_sorted(tri_keys(f[:, 0], f[:, 1], f[:, 2]), u)
        if orphan.any():
            out.append(f"{int(orphan.sum())} tagged triangles are not a face of any tetrahedron")
    return out


def tet_mesh_problems(mesh: VolumeMesh) -> list[str]:
    """Conformity of a tetrahedral mesh beyond ``validate``: no face in more than two
    tets (validate checks that), no hanging nodes (every boundary face of the tets is
    closed up, i.e. the boundary surface has no boundary edges), and every tagged
    face a face of some tetrahedron."""
    if keys_fit(mesh.n_points):
        return _tet_mesh_problems_keyed(mesh)
    return _conformity_by_rows(np.asarray(mesh.cells, np.int64)[:, TET_FACES].reshape(-1, 3),
                               mesh.faces if mesh.n_faces else None, ("tetrahedra", "tetrahedron"),
                               "tagged triangles", hanging=True)


def conformity_problems(mesh: VolumeMesh) -> list[str]:
    """The volume-conformity check (requirement ``conforming``) of a tetrahedral or
    hexahedral mesh."""
    return tet_mesh_problems(mesh) if mesh.cell_type == "tetra" else hex_mesh_problems(mesh)


VOLUME_OUTPUT_REQUIREMENTS = ("no_inverted", "no_degenerate", "conforming", "tagged")


def failures(mesh, requirements) -> list[str]:
    if isinstance(mesh, Surface):
        return surface_failures(mesh, requirements)
    return volume_failures(mesh, requirements)


def failures_each(mesh, requirements) -> dict[str, list[str]]:
    """The problems of each requirement separately, computing each fact once
    (edges, components, self-intersections are shared between requirements)."""
    if isinstance(mesh, Surface):
        facts = SurfaceFacts.of(mesh)
        return {r: surface_failures(mesh, [r], facts) for r in requirements}
    return {r: volume_failures(mesh, [r]) for r in requirements}


def ensure(mesh, requirements, path=None, what: str = "") -> None:
    """Raise MeshError (exit 2) naming the first unmet requirement."""
    probs = failures(mesh, requirements)
    if probs:
        extra = f" ({len(probs) - 1} more problems; run 'cardiomesh check')" if len(probs) > 1 else ""
        raise MeshError(f"{what}{probs[0]}{extra}", path)


def require_tags_exist(mesh, tags: Iterable[int], path, what: str = "tag") -> None:
    tags = list(tags)
    if not tags:
        return
    # int() of the distinct values only (a Python loop over a million tags cost 0.07 s per call)
    present = set(map(int, topology.unique_sorted(mesh.tags if isinstance(mesh, Surface) else
                                     (mesh.face_tags if mesh.face_tags is not None else [])))) if mesh.has_tags else set()
    if isinstance(mesh, VolumeMesh) and mesh.volume_tags is not None:
        present |= set(map(int, topology.unique_sorted(mesh.volume_tags)))
    missing = [t for t in tags if t not in present]
    if missing:
        raise InputError(f"{what} {', '.join(map(str, missing))} not on the mesh", path,
                         hint="tags present: " + (", ".join(map(str, sorted(present))) or "none"))


def require_point_array(mesh, name: str, path, *, components: int | None = 1, finite_on=None):
    """The named point array as float64, checked for existence, length and type.

    ``components=None`` accepts any number of components and returns (n, k);
    ``finite_on`` (a point mask or ids) limits the finiteness check to those points."""
    if name not in mesh.point_data:
        cell = " (it is a cell array; point arrays are needed)" if name in mesh.cell_data else ""
        raise InputError(f"no point array {name!r}{cell}", path,
                         hint="point arrays: " + (", ".join(sorted(mesh.point_data)) or "none"))
    arr = np.asarray(mesh.point_data[name])
    if arr.dtype.kind not in "fiub":
        raise InputError(f"point array {name!r} is not numeric ({arr.dtype})", path)
    if arr.shape[0] != mesh.n_points:
        raise InputError(f"point array {name!r} has {arr.shape[0]} values for {mesh.n_points} points", path)
    if components == 1 and arr.ndim > 1 and arr.shape[1] != 1:
        raise InputError(f"point array {name!r} has {arr.shape[1]} components; a scalar is needed", path)
    arr = arr.astype(np.float64).reshape(mesh.n_points, -1)
    checked = arr if finite_on is None else arr[finite_on]
    bad = ~np.all(np.isfinite(checked), axis=1)
    if bad.any():
        where = "" if finite_on is None else " of the known tags"
        raise InputError(f"point array {name!r} has non-finite values on {int(bad.sum())} points{where}", path)
    return arr[:, 0] if components == 1 else arr


def unit_hint(mesh, diagonal: float | None = None) -> str | None:
    """A hint when the mesh looks like it is in metres (``diagonal``: ``mesh.diagonal()``
    when the caller has it)."""
    d = mesh.diagonal() if diagonal is None else diagonal
    if np.isfinite(d) and 0 < d < METRES_DIAGONAL:
        return (f"bounding-box diagonal is {d:.3g}: a heart-sized mesh this small is probably in metres "
                "(cardiomesh lengths are in the file's units, usually mm; scale it with 'cardiomesh convert --scale 1000')")
    return None
