"""Boundary rings: extraction, stable labels, orientation and selection.

A ring is a closed boundary loop of a surface, ordered so that it follows the
orientation of its triangles (the surface lies to the left when walking along
it with the normal up).  Rings get labels ``R1``, ``R2``, ... sorted by the tag
of the triangles along them, then by centroid (x, then y, then z, rounded):
the same geometry gives the same labels whatever the file's vertex order.
Concentric rings of one tag (centroids closer than ``CONCENTRIC_FRACTION`` of the
smaller one's radius: an annulus' two borders) share their group's centroid and go
by size, larger (more points) first, so a segmentation's jagged rings, whose
centroids wander by a fraction of a voxel, keep the labels the clean rings have.

Selectors (``--ring1``, ``--ring-in``, ...): a label (``R2``), ``near:X,Y,Z``
(the ring whose centroid is nearest), ``tag:T`` (the only ring along tag T),
or ``auto`` (decided by the command, e.g. the closest pair of rings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import topology
from ..errors import InputError
from ..mesh import Surface


@dataclass
class Ring:
    label: str
    vertices: np.ndarray   # ordered vertex ids into the surface
    points: np.ndarray     # (n, 3)
    tag: int | None        # most common tag of the triangles along the ring
    perimeter: float
    centroid: np.ndarray
    normal: np.ndarray     # unit normal of the best-fit plane, right-handed with the ring order

    @property
    def n_points(self) -> int:
        return int(len(self.vertices))

    def as_dict(self) -> dict:
        return {"label": self.label, "points": self.n_points, "tag": self.tag,
                "perimeter": round(self.perimeter, 6),
                "centroid": [round(float(c), 6) for c in self.centroid],
                "normal": [round(float(c), 6) for c in self.normal]}


def _ring_normal(pts: np.ndarray) -> np.ndarray:
    c = pts.mean(0)
    # Newell's method: right-handed with the traversal order
    nxt = np.roll(pts, -1, axis=0)
    n = np.cross(pts - c, nxt - c).sum(0)
    norm = np.linalg.norm(n)
    return n / norm if norm > 0 else np.array([0.0, 0.0, 1.0])


def extract_rings(s: Surface, tris_mask: np.ndarray | None = None, info: topology.EdgeInfo | None = None) -> list[Ring]:
    """All boundary rings of the surface (or of the triangles in ``tris_mask``).
    ``info``: the surface's ``topology.edge_info`` when the caller has it (no mask)."""
    tris = s.triangles if tris_mask is None else s.triangles[tris_mask]
    tags = None if s.tags is None else (s.tags if tris_mask is None else s.tags[tris_mask])
    info = topology.edge_info(tris) if info is None or tris_mask is not None else info
    loops = topology.boundary_loops(tris, info)
    if not loops:
        return []
    # tag along each ring: the tag of the triangle owning each boundary half-edge
    he = topology.boundary_halfedges(tris, info)      # the boundary rows only (same rows)
    he_tri = info.boundary_halfedge_ids() // 3
    NONE = np.iinfo(np.int64).min
    owner = np.full(int(tris.max()) + 1 if len(tris) else 0, NONE, np.int64)
    if tags is not None:
        owner[he[:, 0]] = tags[he_tri]  # the tag of the triangle owning each boundary half-edge
    rings = []
    for loop in loops:
        pts = s.points[loop]
        seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
        tag = None
        if tags is not None:
            vals = owner[loop]
            vals = vals[vals != NONE]
            if len(vals):
                u, c = np.unique(vals, return_counts=True)
                tag = int(u[np.argmax(c)])
        rings.append(Ring("", loop, pts, tag, float(seg.sum()), pts.mean(0), _ring_normal(pts)))
    diag = s.diagonal() or 1.0
    # nested rings round (nearly) one centre — the inner and outer rings of an annulus —
    # are ordered by size, not by their centroids' last digits: a segmentation's jagged
    # rings move the centroids by a fraction of a voxel
    group_centre = _concentric_groups(rings)

    def key(i_r):
        i, r = i_r
        c = np.round(group_centre[i] / diag, 6)
        return (r.tag if r.tag is not None else -(2 ** 31), float(c[0]), float(c[1]), float(c[2]),
                -r.n_points, -round(r.perimeter / diag, 6))

    rings = [r for _, r in sorted(enumerate(rings), key=key)]
    for i, r in enumerate(rings, 1):
        r.label = f"R{i}"
    return rings


#: rings of one tag whose centroids are closer than this × the smaller ring's mean radius are
#: concentric (two rings side by side are at least the sum of their radii apart).  0.15 was
#: too tight: two-chambers at 0.6 mm voxels cuts an endocardial rim whose centroid sits 0.21 ×
#: its radius off the epicardial one, the labels went by centroid and the walls swapped tags
CONCENTRIC_FRACTION = 0.5


def _concentric_groups(rings: list[Ring]) -> list[np.ndarray]:
    """Per ring, the centroid its label order uses: the lexicographically smallest
    centroid of its group of concentric rings of the same tag (itself when alone)."""
    n = len(rings)
    out = [r.centroid for r in rings]
    if n < 2:
        return out
    radius = np.array([max(float(np.mean(np.linalg.norm(r.points - r.centroid, axis=1))), 0.0) for r in rings])
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):      # loop over ring pairs (few rings)
        for j in range(i + 1, n):
            if rings[i].tag != rings[j].tag:
                continue
            if np.linalg.norm(rings[i].centroid - rings[j].centroid) < CONCENTRIC_FRACTION * min(radius[i], radius[j]):
                parent[find(i)] = find(j)
    roots: dict[int, np.ndarray] = {}
    for i in range(n):
        k = find(i)
        c = rings[i].centroid
        if k not in roots or tuple(c) < tuple(roots[k]):
            roots[k] = c
    return [roots[find(i)] for i in range(n)]


def select_ring(rings: list[Ring], selector: str | None, of: str | None = None, what: str | None = None) -> Ring:
    """One ring by label, ``near:X,Y,Z`` or ``tag:T``; with no selector the only ring.
    ``what``: the caller's parameter that holds the selector (errors name it, so a
    command shows its option), or None for a plain "ring"; ``of``: the caller's
    parameter that holds the surface of the rings (errors name it too, so a command
    with two inputs names the right file)."""
    lead, for_ = (what, f"`{what}`") if what else ("ring", "the ring")
    what = tuple(x for x in (what, of) if x) or None
    if not rings:
        raise InputError(f"no boundary ring to select for {for_} (the surface is closed)", param=what)
    labels = ", ".join(f"{r.label} ({r.n_points} points, centroid {np.round(r.centroid, 2).tolist()})" for r in rings)
    if selector is None or selector == "auto":
        if len(rings) == 1:
            return rings[0]
        raise InputError(f"{len(rings)} boundary rings: choose one for {for_}", param=what,
                         hint=f"{for_ if what else 'a'} LABEL or near:X,Y,Z; rings: {labels}")
    sel = selector.strip()
    if sel.lower().startswith("near:"):
        from ..values import parse_point

        try:
            p = np.array(parse_point(sel[5:], lead))
        except InputError as exc:
            raise InputError(exc.message, param=what) from None
        d = [float(np.linalg.norm(r.centroid - p)) for r in rings]
        return rings[int(np.argmin(d))]
    if sel.lower().startswith("tag:"):
        try:
            t = int(sel[4:])
        except ValueError:
            raise InputError(f"{lead}: {sel!r} is not tag:INTEGER", param=what) from None
        hits = [r for r in rings if r.tag == t]
        if len(hits) != 1:
            raise InputError(f"{lead}: {len(hits)} rings along tag {t}", hint=f"rings: {labels}", param=what)
        return hits[0]
    for r in rings:
        if r.label.lower() == sel.lower():
            return r
    raise InputError(f"unknown ring {sel!r} for {for_}", hint=f"rings: {labels}", param=what)
