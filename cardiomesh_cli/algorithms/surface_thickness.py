"""Surface thickness (Fedele & Quarteroni, Section 2.3.2): eq. (10) for one cavity
and eq. (11) with the septum (two internal walls), then defined on the untagged rest
by projection from the tagged region's boundary or by harmonic extension."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence
import numpy as np
from ..errors import InputError, MeshError
from ..kernels.point_fields import dirichlet_solve
from ..kernels.topology import unique_sorted


# --------------------------------------------------------------------------- thickness

def _wall(surf_points: np.ndarray, surf_tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices a set of triangles uses and the triangles renumbered into them."""
    used = np.zeros(len(surf_points), bool)
    used[surf_tris.ravel()] = True  # a mask, not np.unique: numpy 2.4's hash unique is slow on millions of ids
    idx = np.flatnonzero(used)
    remap = np.full(len(surf_points), -1, np.int64)
    remap[idx] = np.arange(len(idx))
    return (np.ascontiguousarray(surf_points[idx], np.float64),
            np.ascontiguousarray(remap[surf_tris], np.int64))


def _distance_to(points_query: np.ndarray, surf_points: np.ndarray, surf_tris: np.ndarray,
                 workers: int | None = None) -> np.ndarray:
    from ..kernels.distance import point_surface_distance

    if len(points_query) == 0:
        return np.zeros(0)
    V, W = _wall(surf_points, surf_tris)
    d, _closest, _face = point_surface_distance(np.ascontiguousarray(points_query, np.float64), V, W,
                                                workers=workers)
    return np.asarray(d, np.float64)


def _shares(sizes: Sequence[int], workers: int) -> list[list[tuple[int, int, int]]]:
    """Split the concatenated queries of all jobs into ``workers`` equal contiguous
    shares: per worker a list of (job, lo, hi).  A job cut between two workers
    costs one extra tree build; uneven jobs on whole workers cost more."""
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    bounds = np.linspace(0, starts[-1], workers + 1).round().astype(np.int64)
    out = []
    for w in range(workers):
        a, b = int(bounds[w]), int(bounds[w + 1])
        out.append([(j, max(a, int(starts[j])) - int(starts[j]), min(b, int(starts[j + 1])) - int(starts[j]))
                    for j in range(len(sizes)) if min(b, int(starts[j + 1])) > max(a, int(starts[j]))])
    return out


#: below this many thickness queries in all, one process (a fork and the shares cost ~10-20 ms)
THICKNESS_PARALLEL_MIN = 20_000


def _distance_jobs(P: np.ndarray, F: np.ndarray, jobs) -> list[np.ndarray]:
    """Distances of the points in each ``need`` mask from the triangles ``wall`` (0 elsewhere).

    libigl's queries run on one core and hold the GIL, so with idle cores
    (``distance.process_workers``) and enough queries the queries of all jobs,
    taken together, are cut into equal shares computed by
    :func:`distance.forked_fill` (the parent one, forked children the others);
    the values are those of a sequential run.  The queries are taken in Morton (Z-curve)
    order: the tree walks of neighbouring points touch the same nodes, which
    keeps a large tree in cache.  On the 1M-triangle sphere pair with its vertex
    and triangle numbering shuffled, one wall's 250k queries took 40 s in vertex
    order and 10 s in Morton order (6-9 s with the coherent original numbering,
    where the order makes no difference).
    """
    from ..kernels.parallel import process_workers

    idx = [np.flatnonzero(need) for _w, need in jobs]
    idx = [i[_morton_order(P[i])] for i in idx]
    sizes = [len(i) for i in idx]
    total = sum(sizes)
    workers = process_workers() if total >= THICKNESS_PARALLEL_MIN else 1
    out = [np.zeros(len(P)) for _ in jobs]
    if workers <= 1:
        for (wall, _need), i, d in zip(jobs, idx, out):
            d[i] = _distance_to(P[i], P, F[wall])
        return out
    import igl  # noqa: F401  once in the parent: imported in each forked child it cost ~0.25 s

    from ..kernels.parallel import forked_fill

    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def run(share, flat):
        for j, lo, hi in share:
            q = idx[j][lo:hi]
            flat[starts[j] + lo:starts[j] + hi, 0] = _distance_to(P[q], P, F[jobs[j][0]], workers=1)

    flat = forked_fill(total, 1, [sh for sh in _shares(sizes, workers) if sh], run)[:, 0]
    for j, (i, d) in enumerate(zip(idx, out)):
        d[i] = flat[starts[j]:starts[j + 1]]
    return out


def _morton_order(X: np.ndarray, bits: int = 10) -> np.ndarray:
    """Permutation putting points in Z-curve order of a 2^bits grid on their bounding box."""
    if len(X) < 2:
        return np.arange(len(X))
    lo = X.min(0)
    ext = float((X.max(0) - lo).max()) or 1.0
    g = np.clip(((X - lo) * ((2 ** bits - 1) / ext)).astype(np.uint64), 0, 2 ** bits - 1)
    code = np.zeros(len(X), np.uint64)
    for k in range(3):  # spread the bits of each coordinate to every third position
        v = g[:, k]
        v = (v | (v << np.uint64(16))) & np.uint64(0x030000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x0300F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x030C30C3)
        v = (v | (v << np.uint64(2))) & np.uint64(0x09249249)
        code |= v << np.uint64(k)
    from ..kernels.topology import sort_with_order

    return sort_with_order(code.astype(np.int64))[1]   # 30-bit codes: packed value sort


def thickness_from_distances(d_ext: np.ndarray, d_int1: np.ndarray,
                             d_int2: np.ndarray | None = None) -> np.ndarray:
    """Eq. (10) (one internal wall) or eq. (11) (two internal walls and a septum).

    Each argument is the unsigned distance of a point from the external wall and
    from the internal wall(s); the distance of a point from the wall it lies on is 0.
    """
    if d_int2 is None:
        return np.maximum(d_ext, d_int1)                                     # eq. (10)
    d_int = np.minimum(d_int1, d_int2)                                       # distance from T_INT1 ∪ T_INT2
    return np.maximum(np.minimum(np.maximum(d_int1, d_int2), d_ext), d_int)  # eq. (11)


@dataclass
class ThicknessResult:
    thickness: np.ndarray        # (n,) on every point
    tagged: np.ndarray           # (n,) bool: points of T = T_EXT ∪ T_INT (eq. 10/11 directly)
    extended: np.ndarray         # (n,) bool: points defined by projection / harmonic extension
    info: dict = field(default_factory=dict)


def _boundary_edges_between(triangles: np.ndarray, in_t: np.ndarray) -> np.ndarray:
    """Edges shared by a triangle in ``in_t`` and one outside it (the common ring Γ)."""
    from ..kernels import topology

    he = topology.halfedges(triangles)
    owner_in = np.repeat(in_t, 3)
    lo = np.minimum(he[:, 0], he[:, 1])
    hi = np.maximum(he[:, 0], he[:, 1])
    n = int(triangles.max()) + 1 if len(triangles) else 1
    key = lo * n + hi
    k_in = unique_sorted(key[owner_in])
    k_out = unique_sorted(key[~owner_in])
    common = np.intersect1d(k_in, k_out, assume_unique=True)
    return np.stack([common // n, common % n], 1)


def project_from_edges(query: np.ndarray, points: np.ndarray, edges: np.ndarray,
                       values: np.ndarray) -> np.ndarray:
    """Value at the nearest point of a set of segments (linear along each segment).

    The segment is the one libigl's AABB walk returns with the closest point
    (before: the nearest of 8 KD-tree candidates by midpoint, which imported
    scipy.spatial, 0.12-0.25 s of a 75k-triangle biventricular command; the
    values came out identical on the bundled LV and biventricular walls and on
    33k/75k-triangle samples).
    """
    from ..kernels.distance import point_polyline_distance

    vals = np.asarray(values, np.float64)
    if len(query) == 0:
        return np.zeros((0,) + vals.shape[1:])
    edges = np.ascontiguousarray(edges, np.int64)
    _d, closest, seg = point_polyline_distance(np.ascontiguousarray(query, np.float64),
                                               np.ascontiguousarray(points, np.float64), edges,
                                               return_index=True)
    closest = np.asarray(closest, np.float64)
    a, b = points[edges[seg, 0]], points[edges[seg, 1]]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    t = np.divide(np.einsum("ij,ij->i", closest - a, ab), L2, out=np.zeros(L2.shape), where=L2 > 0)
    t = np.clip(t, 0.0, 1.0)
    va, vb = vals[edges[seg, 0]], vals[edges[seg, 1]]
    if vals.ndim == 1:
        return (1 - t) * va + t * vb
    return (1 - t)[:, None] * va + t[:, None] * vb


def thickness_field(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray,
                      internal: Sequence[int], external: Sequence[int],
                      internal2: Sequence[int] = (), extend: str = "project") -> ThicknessResult:
    """Section 2.3.2: the thickness τ on every point of a tagged wall surface.

    Steps 1–3 compute the unsigned distances of the points of T = T_EXT ∪ T_INT
    from the walls and combine them with eq. (10) or (11); the distance of a point
    from the wall it lies on is zero, so only the non-trivial distances are
    queried.  Step 4 defines τ on Σ \\ T by projecting the value at the nearest
    point of ∂T (``extend="project"``) or by a harmonic extension with τ fixed on
    T (``extend="harmonic"``, Section 2.3.1).
    """
    if extend not in ("project", "harmonic"):
        raise InputError(f"unknown extension {extend!r}", hint="project or harmonic")
    P = np.ascontiguousarray(points, np.float64)
    F = np.ascontiguousarray(triangles, np.int64)
    tags = np.asarray(tags)
    n = len(P)
    groups = {"internal": list(internal), "internal2": list(internal2), "external": list(external)}
    seen: dict[int, str] = {}
    for name, ts in groups.items():
        for t in ts:
            if t in seen and seen[t] != name:
                raise InputError(f"tag {t} is given both as {seen[t]} and {name}")
            seen[t] = name
    tri_i1 = np.isin(tags, internal)
    tri_i2 = np.isin(tags, list(internal2)) if internal2 else np.zeros(len(F), bool)
    tri_e = np.isin(tags, external)
    for name, m in (("internal", tri_i1), ("external", tri_e)) + ((("internal2", tri_i2),) if internal2 else ()):
        if not m.any():
            raise InputError(f"the {name} wall (tags {', '.join(map(str, groups[name]))}) has no triangles")
    on_i1, on_i2, on_e = (np.zeros(n, bool) for _ in range(3))
    on_i1[F[tri_i1].ravel()] = True
    on_i2[F[tri_i2].ravel()] = True
    on_e[F[tri_e].ravel()] = True
    in_T = on_i1 | on_i2 | on_e

    two = bool(internal2)
    if not two:
        jobs = [(tri_e, in_T & ~on_e), (tri_i1, in_T & ~on_i1)]
    else:
        # which distances eq. (11) needs: D_EXT on the internal walls, the other
        # internal wall on each internal wall (septum), both on the external wall
        jobs = [(tri_e, in_T & ~on_e & (on_i1 | on_i2)), (tri_i1, in_T & ~on_i1), (tri_i2, in_T & ~on_i2)]
    dists = _distance_jobs(P, F, jobs)
    tau_T = thickness_from_distances(*dists)
    tau = np.where(in_T, tau_T, 0.0)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    rest = used & ~in_T
    info = {"tagged_points": int(in_T.sum()), "extended_points": int(rest.sum())}
    if rest.any():
        in_t_tri = tri_i1 | tri_i2 | tri_e
        if extend == "project":
            edges = _boundary_edges_between(F, in_t_tri)
            if len(edges) == 0:
                raise MeshError("the untagged part of the surface does not touch the internal/external walls; "
                                "cannot project the thickness onto it")
            idx = np.flatnonzero(rest)
            tau[idx] = project_from_edges(P[idx], P, edges, tau)
        else:
            region = np.zeros(n, bool)
            region[F[~in_t_tri].ravel()] = True
            fixed = np.flatnonzero(in_T & region)
            sol = dirichlet_solve(P, F[~in_t_tri], fixed, tau[fixed], "thickness extension")[:, 0]
            tau[rest] = sol[rest]
    return ThicknessResult(tau, in_T, rest, info)


def check_walls(surface, internal, external, internal2=(), allow_open: bool = False):
    """The input conditions of the algorithm: both walls present, tags disjoint, a closed wall."""
    from ..validate import require_tags_exist
    from ..validate import failures

    if not surface.has_tags:
        raise InputError("no tags: the thickness needs the internal and external walls as tags")
    if not internal or not external:
        raise InputError("give both `internal` and `external` tags", param=("internal", "external"))
    require_tags_exist(surface, internal, None, "internal tag")
    require_tags_exist(surface, external, None, "external tag")
    require_tags_exist(surface, internal2, None, "internal2 tag")
    groups = [("internal", set(internal)), ("internal2", set(internal2)), ("external", set(external))]
    for i in range(3):
        for j in range(i + 1, 3):
            both = groups[i][1] & groups[j][1]
            if both:
                raise InputError(f"tag {sorted(both)[0]} is in both `{groups[i][0]}` and `{groups[j][0]}`",
                                 param=(groups[i][0], groups[j][0]))
    if not allow_open:
        probs = failures(surface, ["closed"])
        if probs:
            raise MeshError(f"{probs[0]}: the thickness needs both walls of a closed wall surface",
                            hint="close the base first, or pass `allow_open` if the walls face each other anyway",
                            param="allow_open")


def surface_thickness(surface, internal, external, internal2=(), name: str = "thickness",
                      extend: str = "project", allow_open: bool = False):
    """A copy of ``surface`` with the thickness in point array ``name``."""
    check_walls(surface, list(internal), list(external), list(internal2), allow_open=allow_open)
    res = thickness_field(surface.points, surface.triangles, surface.tags, list(internal), list(external),
                          list(internal2), extend)
    out = surface.copy()
    out.point_data[name] = res.thickness
    return out
