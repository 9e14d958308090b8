"""What both gmsh volume meshers share (the conforming engine of one surface,
``tetrahedral_meshing``, and one volume per label, ``multi_region``): the region
detection of a closed surface, gmsh sessions run in a forked child and their
stages, size fields, and the surface's point data carried inside.

gmsh, igl and scipy are imported inside the functions."""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from ..mesh import Surface, VolumeMesh


# ----------------------------------------------------------------- regions of a closed surface


def surface_regions(s: Surface):
    """Closed components of a surface and their nesting.

    Returns (labels per triangle, n components, parent per component (-1 for
    outermost), depth per component).  A component is inside another when the
    winding number of the other at one of its triangle centroids is > 1/2.
    """
    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    parent = np.full(n, -1, np.int64)
    depth = np.zeros(n, np.int64)
    if n == 1:
        return lab, n, parent, depth
    import igl

    first = np.array([int(np.flatnonzero(lab == c)[0]) for c in range(n)])  # loop over components
    probe = s.points[s.triangles[first]].mean(axis=1)
    inside = np.zeros((n, n), bool)  # inside[i, j]: component j lies inside component i
    V = np.ascontiguousarray(s.points, np.float64)
    for i in range(n):
        F = np.ascontiguousarray(s.triangles[lab == i], np.int64)
        w = np.asarray(igl.winding_number(V, F, np.ascontiguousarray(probe, np.float64))).reshape(-1)
        inside[i] = np.abs(w) > 0.5
        inside[i, i] = False
    depth = inside.sum(axis=0)
    for j in range(n):
        cands = np.flatnonzero(inside[:, j])
        if len(cands):
            parent[j] = int(cands[np.argmax(depth[cands])])
    return lab, n, parent, depth


def size_background(points: np.ndarray, values: np.ndarray):
    """A background tetrahedral mesh carrying per-point sizes: the Delaunay
    tetrahedralisation of the surface points, so the surface size is interpolated
    linearly inside the volume (as TetGen interpolates a surface metric)."""
    from scipy.spatial import Delaunay

    tri = Delaunay(points, qhull_options="Qbb Qc Qz Q12")
    tets = np.asarray(tri.simplices, np.int64)
    return points, tets, np.asarray(values, np.float64)


# ----------------------------------------------------------------- conforming engine (gmsh)


#: ``conforming_tetmesh`` lets HXT interpolate the surface's own sizes when the size
#: array asks, at 90% of the surface vertices, for within this factor of the mean length
#: of the vertex's surface edges (a surface remeshed to the size array, as in the
#: pipelines): the same linear field, 8x faster than a background view
SURFACE_SIZE_MATCH = 1.3


def surface_realises_sizes(s: Surface, values: np.ndarray, factor: float = SURFACE_SIZE_MATCH) -> bool:
    """Whether the surface's edges already have the per-point sizes ``values``: at 90%
    of the vertices, values / (mean length of the vertex's edges) is within
    [1/factor, factor]."""
    t = np.asarray(s.triangles, np.int64)
    if len(t) == 0:
        return False
    a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
    d = s.points[a] - s.points[b]
    length = np.sqrt((d * d).sum(1))
    n = s.n_points
    total = np.bincount(a, length, n) + np.bincount(b, length, n)
    count = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    used = count > 0
    ratio = np.asarray(values, np.float64)[used] / (total[used] / count[used])
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = np.abs(np.log(ratio))
    return bool(np.all(np.isfinite(spread)) and np.percentile(spread, 90) <= np.log(factor))


def _gmsh_session(terminal: bool = False):
    """A fresh gmsh; ``terminal``: its information messages on standard output (the
    forked child's, which :func:`run_isolated` relays to the progress display)."""
    import gmsh  # its OpenMP threads wait passively: cardiomesh_cli/__init__.py sets OMP_WAIT_POLICY

    if gmsh.isInitialized():
        gmsh.finalize()
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 1 if terminal else 0)
    gmsh.option.setNumber("General.Verbosity", 4 if terminal else 1)
    return gmsh


def gmsh_stage(line: str) -> str | None:
    """The stage a gmsh information line names ("Info    : [ 40%] Meshing surface 3"
    -> "[ 40%] Meshing surface 3"), or None for anything else."""
    import re

    m = re.match(r"^Info\s*:\s*(.+?)\s*$", line)
    if not m:
        return None
    text = m.group(1).rstrip(".")
    return text[:70] if text else None


class GmshCrashed(MeshError):
    """gmsh crashed the (forked) process that ran it: the surface is to blame, not the command."""


#: a constant size above this many times the surface's median edge grows from the surface
GRADE_ABOVE = 1.5
#: growth of that size per unit distance from the surface: MMG's default gradation 1.3
#: (h(x + h) <= 1.3 h) as a slope
GRADE = 0.3


def _median_edge(s: Surface) -> float:
    t = np.asarray(s.triangles, np.int64)
    if not len(t):
        return 0.0
    d = s.points[t[:, 1]] - s.points[t[:, 0]]
    return float(np.median(np.sqrt((d * d).sum(1))))


def _set_sizes(gmsh, s: Surface, size, size_values, size_field: str) -> None:
    """gmsh's size options and fields for a constant ``size``, per-point ``size_values``
    (HXT interpolating the surface's edge lengths when the surface realises them, else a
    background view) or neither (the surface's own edge lengths)."""
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    h0 = _median_edge(s) if size is not None else 0.0
    if size is not None and size > GRADE_ABOVE * h0 > 0:
        # a constant size far above the surface's edges: tetrahedra of the size against
        # triangles a third of it are slivers gmsh's optimiser spends seconds to minutes on
        # (a 7k-triangle chamber of edge 0.9 at size 3: 9.0 s, worst 0.145); grown from the
        # surface by GRADE per unit distance: 0.3 s, worst 0.264 (and more tetrahedra near it)
        d = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(d, "SurfacesList", [t for _, t in gmsh.model.getEntities(2)])
        f = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(f, "F", f"Min({float(size)!r}, {h0!r} + {GRADE!r} * F{d})")
        gmsh.model.mesh.field.setAsBackgroundMesh(f)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeMax", float(size))
    elif size is not None:
        f = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(f, "F", repr(float(size)))
        gmsh.model.mesh.field.setAsBackgroundMesh(f)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeMax", float(size))
    elif size_values is not None and (size_field == "surface" or (
            size_field == "auto" and surface_realises_sizes(s, size_values))):
        # measured on a 61k-triangle biv-wall, 270k tetrahedra, 1 thread: 6.7 s
        # (the background view: 55.9 s; a constant size: 8.0 s)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", float(np.max(size_values)))
    elif size_values is not None:
        bp, bt, bv = size_background(s.points, size_values)
        view = gmsh.view.add("size")
        # list-based scalar tetrahedra: x1..x4, y1..y4, z1..z4, v1..v4 per element
        data = np.concatenate([bp[bt].transpose(0, 2, 1).reshape(-1, 12), bv[bt]], axis=1)
        gmsh.view.addListData(view, "SS", len(bt), np.ascontiguousarray(data).ravel())
        f = gmsh.model.mesh.field.add("PostView")
        gmsh.model.mesh.field.setNumber(f, "ViewTag", view)
        gmsh.model.mesh.field.setAsBackgroundMesh(f)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeMax", float(np.max(size_values)))
    else:
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)


def _carry_surface_point_data(s: Surface, out: VolumeMesh) -> None:
    """Point arrays of the surface: exact on its vertices; the new interior points
    take the value of the nearest surface vertex."""
    if not s.point_data:
        return
    from scipy.spatial import cKDTree

    n = s.n_points
    extra = out.points[n:]
    if len(extra):
        _, nearest = cKDTree(s.points).query(extra, workers=-1)  # exact: the same neighbours on any worker count
    for k, v in s.point_data.items():
        v = np.asarray(v)
        if len(v) != n:
            continue
        out.point_data[k] = np.concatenate([v, v[nearest]]) if len(extra) else v.copy()


def gmsh_nodes(node_tags: np.ndarray, coords: np.ndarray, n: int, hint: str):
    """gmsh's nodes in cardiomesh's numbering: the surface's n nodes (gmsh tags 1..n) keep
    their ids 0..n-1, new interior nodes follow.  Returns (coordinates, gmsh tag -> id)."""
    order = np.argsort(node_tags)
    node_tags, coords = node_tags[order], coords[order]
    if len(node_tags) < n or not np.array_equal(node_tags[:n], np.arange(1, n + 1)):
        raise MeshError("gmsh changed the surface nodes", hint=hint, param="engine")
    remap = np.full(int(node_tags.max()) + 1, -1, np.int64)
    remap[node_tags] = np.arange(len(node_tags))
    return coords, remap


def run_gmsh(fn, *args, what: str, hint: str, listen=None):
    """``fn(*args, terminal)`` in a forked child (:func:`run_isolated`): a crash there (gmsh
    segfaults on some sliver surfaces) is a :class:`GmshCrashed` naming ``what``, not the end
    of the process.  On a terminal the running step's line shows gmsh's stages as they come;
    ``listen`` also gets every line gmsh writes (its own error messages, e.g. where two
    facets intersect)."""
    from .. import console
    from ..kernels.parallel import ChildCrashed, run_isolated

    live = console.live()

    def on_output(line):
        if listen is not None:
            listen(line)
        stage = gmsh_stage(line) if live else None
        if stage:
            console.advance(stage=f"gmsh: {stage}")

    try:
        return run_isolated(fn, *args, live, on_output=on_output if (live or listen is not None) else None)
    except ChildCrashed as exc:
        raise GmshCrashed(f"gmsh crashed ({exc.signal_name}) {what}", hint=hint, param="engine") from None

