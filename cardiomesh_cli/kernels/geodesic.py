"""Geodesic paths on a triangle surface's edge graph (the draw tagger, no window).

A closed loop of ordered control points is snapped to the nearest surface
vertices and traced by shortest paths (Dijkstra, scipy) along the edges between
consecutive points; the loop's edges then cut the triangle adjacency and the
enclosed region is the component holding a seed point, or the smaller one.
"""

from __future__ import annotations

import numpy as np

from . import topology
from ..errors import InputError
from ..mesh import Surface


def edge_graph(points: np.ndarray, tris: np.ndarray, active: np.ndarray | None = None):
    """Symmetric sparse matrix of edge lengths (of the ``active`` triangles)."""
    from scipy.sparse import coo_matrix

    t = tris if active is None else tris[active]
    n = len(points)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    key = topology.unique_sorted(e[:, 0] * n + e[:, 1])
    e = np.stack([key // n, key % n], 1)
    w = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-300)  # a zero weight would read as "no edge"
    g = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    return g.tocsr()


def snap_to_vertices(s: Surface, pts: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
    from scipy.spatial import cKDTree

    from .levelset import used_vertices

    cand = used_vertices(s.triangles if active is None else s.triangles[active], s.n_points)
    _, i = cKDTree(s.points[cand]).query(np.asarray(pts, np.float64).reshape(-1, 3))
    return cand[i]


def predecessor_path(pred: np.ndarray, src: int, dst: int) -> np.ndarray:
    """The vertices from ``src`` to ``dst`` in a shortest-path tree from ``src`` (``pred``: its
    row of scipy's ``return_predecessors``; ``dst`` reachable)."""
    path = [int(dst)]
    while path[-1] != src:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], np.int64)


def shortest_paths(graph, sources: np.ndarray, targets: np.ndarray, limit: float = np.inf,
                   directed: bool = False) -> list[np.ndarray | None]:
    """Vertex paths from each source to its target (one Dijkstra per distinct source, as far
    as ``limit``); None for a target not reached.  ``directed``: whether ``graph`` is
    directed (False: its edges are taken both ways; a symmetric matrix is searched as is
    with True, a little faster)."""
    from scipy.sparse.csgraph import dijkstra

    uniq, inv = np.unique(sources, return_inverse=True)
    dist, pred = dijkstra(graph, directed=directed, indices=uniq, return_predecessors=True, limit=limit)
    return [predecessor_path(pred[inv[k]], src, dst) if np.isfinite(dist[inv[k], dst]) else None
            for k, (src, dst) in enumerate(zip(sources, targets))]   # loop over the control points


def trace_loop(s: Surface, control_points, active: np.ndarray | None = None) -> np.ndarray:
    """The closed vertex loop through the control points (ordered, first vertex not repeated)."""
    ids = snap_to_vertices(s, control_points, active)
    keep = np.r_[True, ids[1:] != ids[:-1]]
    ids = ids[keep]
    if len(ids) > 1 and ids[-1] == ids[0]:
        ids = ids[:-1]
    if len(topology.unique_sorted(ids)) < 3:
        raise InputError("the control points snap to fewer than 3 distinct surface vertices")
    g = edge_graph(s.points, s.triangles, active)
    paths = shortest_paths(g, ids, np.roll(ids, -1))
    if any(p is None for p in paths):
        raise InputError("two consecutive control points lie on disconnected parts of the surface")
    loop = np.concatenate([p[:-1] for p in paths])
    return loop


def enclosed_region(s: Surface, loop: np.ndarray, inside_point=None, active: np.ndarray | None = None):
    """Triangles enclosed by the closed vertex ``loop``: (bool mask, number of parts)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = s.n_cells
    act = np.ones(m, bool) if active is None else np.asarray(active, bool)
    n = s.n_points
    from .topology import triangle_pairs

    le = np.sort(np.stack([loop, np.roll(loop, -1)], 1), axis=1)
    lkey = topology.unique_sorted(le[:, 0] * n + le[:, 1])
    a, b, key = triangle_pairs(s.triangles, n)
    on_loop = np.isin(key, lkey)
    ok = ~on_loop & act[a] & act[b]
    g = coo_matrix((np.ones(int(ok.sum()), np.int8), (a[ok], b[ok])), shape=(m, m))
    ncomp, lab = connected_components(g, directed=False)
    # components along the loop (both sides of its edges)
    sides = np.concatenate([a[on_loop][act[a[on_loop]]], b[on_loop][act[b[on_loop]]]])
    touching = topology.unique_sorted(lab[sides])
    if len(touching) < 2:
        raise InputError("the traced loop does not enclose a region (it does not separate the surface)",
                         hint="give control points around the region, in order")
    area = topology.triangle_areas(s.points, s.triangles)
    comp_area = np.bincount(lab, weights=area, minlength=ncomp)
    if inside_point is not None:
        import igl

        sel_tris = np.flatnonzero(act)
        _, fi, _ = igl.point_mesh_squared_distance(np.asarray(inside_point, np.float64).reshape(1, 3),
                                                   np.ascontiguousarray(s.points), np.ascontiguousarray(s.triangles[sel_tris]))
        comp = lab[sel_tris[int(np.asarray(fi)[0])]]
        if comp not in set(touching.tolist()):
            raise InputError("the point `inside_point` is not next to the traced loop's region", param="inside_point")
    else:
        comp = touching[np.argmin(comp_area[touching])]
    return (lab == comp) & act, int(len(touching))


__all__ = ["edge_graph", "snap_to_vertices", "predecessor_path", "shortest_paths", "trace_loop", "enclosed_region"]
