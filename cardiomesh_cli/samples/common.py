"""What every sample generator shares: gmsh set-up, tagging of CAD faces,
orientation, the final check, and the :class:`Sample` record."""

from __future__ import annotations

import contextlib
import inspect
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface
from ..kernels.topology import unique_sorted

#: minimum triangle quality (``quality.triangle_quality``) every sample meets
MIN_QUALITY = 0.3

# tags (as the sample data)
LV_BASE, LV_ENDO, LV_EPI, LV_MYOCARDIUM = 5, 6, 7, 8
ENDO_CAP, EPI_CAP, BIV_LV_CAP, BIV_RV_CAP = 101, 102, 103, 104
BIV_MYOCARDIUM = 100
# the multi-chamber heart (the MMWHS label order: 1 LV myocardium, 2 LA, 3 LV, 4 RA, 5 RV, 6 aorta, 7 PA)
HEART_LV_MYO, HEART_LA, HEART_LV, HEART_RA, HEART_RV, HEART_AORTA, HEART_PA = 1, 2, 3, 4, 5, 6, 7
BIV_EPI, BIV_BASE, BIV_LV_ENDO, BIV_RV_ENDO = 1, 2, 3, 4
SHELL_INNER, SHELL_OUTER = 1, 2


# --------------------------------------------------------------------------- gmsh

_GMSH_OPTIONS = {
    "General.Terminal": 0,
    "General.NumThreads": 1,
    "Mesh.Algorithm": 6,              # Frontal-Delaunay (fast); MeshAdapt where it gives slivers
    "Mesh.MeshSizeFromPoints": 0,
    "Mesh.MeshSizeFromCurvature": 0,
    "Mesh.MeshSizeExtendFromBoundary": 1,
    "Mesh.RandomFactor": 1e-9,
    "Geometry.OCCBooleanPreserveNumbering": 1,
}


@contextlib.contextmanager
def _gmsh_model(name: str, size: float):
    """A fresh gmsh model with our options; initialises/finalises gmsh when it
    was not running and restores the options it changed when it was."""
    import gmsh  # OpenMP waits passively: set where the package is imported (cardiomesh_cli/__init__.py)

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(argv=["cardiomesh"], readConfigFiles=False, run=False, interruptible=False)
    opts = dict(_GMSH_OPTIONS, **{"Mesh.MeshSizeMin": size * 0.5, "Mesh.MeshSizeMax": size})
    saved = {}
    for k, v in opts.items():
        try:
            saved[k] = gmsh.option.getNumber(k)
        except Exception:  # pragma: no cover - option unknown in this gmsh
            continue
        gmsh.option.setNumber(k, v)
    previous = None if own else gmsh.model.getCurrent()
    gmsh.model.add(f"cardiomesh-sample-{name}")
    try:
        yield gmsh
    finally:
        try:
            gmsh.model.remove()
        finally:
            if own:
                gmsh.finalize()
            else:
                for k, v in saved.items():
                    gmsh.option.setNumber(k, v)
                if previous:
                    with contextlib.suppress(Exception):
                        gmsh.model.setCurrent(previous)


def _ellipsoid(occ, centre, radii, pole_axis: int = 0) -> int:
    tag = occ.addSphere(0.0, 0.0, 0.0, 1.0)
    # poles on the long axis (the apex), where the parametrisation stays regular
    # after scaling; poles on a short axis give slivers there
    if pole_axis == 0:
        occ.rotate([(3, tag)], 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, np.pi / 2)
    occ.dilate([(3, tag)], 0.0, 0.0, 0.0, *map(float, radii))
    if any(centre):
        occ.translate([(3, tag)], *map(float, centre))
    return tag


def _halfspace_box(occ, axis: int, value: float, keep_above: bool, big: float) -> int:
    """A box covering the half-space that is cut away."""
    lo = [-big, -big, -big]
    ext = [2 * big, 2 * big, 2 * big]
    if keep_above:      # remove everything below value
        lo[axis], ext[axis] = value - big, big
    else:               # remove everything above value
        lo[axis], ext[axis] = value, big
    return occ.addBox(*lo, *ext)


def _bad_faces(gmsh, threshold: float) -> list[int]:
    """Surface entities with a triangle of quality below ``threshold``."""
    from ..kernels.quality import triangle_quality

    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = np.asarray(coords, np.float64).reshape(-1, 3)
    index = np.full(int(np.max(node_tags)) + 1, -1, np.int64)
    index[np.asarray(node_tags, np.int64)] = np.arange(len(node_tags))
    bad = []
    for _, ent in sorted(gmsh.model.getEntities(2)):
        types, _, enodes = gmsh.model.mesh.getElements(2, ent)
        for t, en in zip(types, enodes):
            if t == 2 and len(en):
                q = triangle_quality(coords, index[np.asarray(en, np.int64)].reshape(-1, 3))
                if q.min() < threshold:
                    bad.append(ent)
    return bad


def _generate(gmsh, threshold: float = 0.45) -> None:
    """Mesh the surfaces with Frontal-Delaunay; re-mesh the faces with a triangle
    of quality below ``threshold`` (slivers near the poles of the scaled sphere
    patches) with Delaunay, then, if still needed, with MeshAdapt (robust there
    but slow).  The curve meshes do not change, so the faces stay conforming."""
    gmsh.model.mesh.generate(2)
    for algorithm in (5, 1):
        bad = _bad_faces(gmsh, threshold)
        if not bad:
            return
        for ent in bad:
            gmsh.model.mesh.setAlgorithm(2, ent, algorithm)
        gmsh.model.mesh.clear()
        gmsh.model.mesh.generate(2)


def _extract(gmsh, classify: Callable[[np.ndarray], int | None] | None,
             entity_tags: dict[int, int] | None = None) -> Surface:
    """The triangles of every surface entity, tagged by ``classify(nodes)``
    (None drops the face), or by ``entity_tags[entity]`` when that is given.
    Points are compacted; orientation is fixed later."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = np.asarray(coords, np.float64).reshape(-1, 3)
    node_tags = np.asarray(node_tags, np.int64)
    index = np.full(int(node_tags.max()) + 1, -1, np.int64)
    index[node_tags] = np.arange(len(node_tags))
    tris, tags = [], []
    for _, ent in sorted(gmsh.model.getEntities(2)):
        types, _, enodes = gmsh.model.mesh.getElements(2, ent)
        faces = [index[np.asarray(en, np.int64)].reshape(-1, 3) for t, en in zip(types, enodes) if t == 2]
        if not faces:
            continue
        f = np.vstack(faces)
        if entity_tags is not None:
            tag = entity_tags[ent]
        else:
            inner, _, _ = gmsh.model.mesh.getNodes(2, ent, includeBoundary=False)
            probe = coords[index[np.asarray(inner, np.int64)]] if len(inner) else coords[unique_sorted(f)]
            tag = classify(probe)
        if tag is None:
            continue
        tris.append(f)
        tags.append(np.full(len(f), tag, np.int32))
    if not tris:
        raise MeshError("sample: gmsh produced no triangles")
    t = np.vstack(tris)
    used, inv = np.unique(t, return_inverse=True)
    return Surface(coords[used], inv.reshape(-1, 3), np.concatenate(tags))


def _ell_level(p: np.ndarray, centre, radii) -> np.ndarray:
    """Approximate signed distance to an axis-aligned ellipsoid (< 0 inside)."""
    q = (p - np.asarray(centre, float)) / np.asarray(radii, float)
    return (np.sqrt((q * q).sum(1)) - 1.0) * float(min(radii))


def _closest(p: np.ndarray, levels: dict[int, np.ndarray]) -> int:
    """The key whose |level| is smallest on average over the probe points."""
    best = min(levels.items(), key=lambda kv: float(np.mean(np.abs(kv[1]))))
    return best[0]


# ----------------------------------------------------------------- orientation

def _fan_closed_volume(points: np.ndarray, tris: np.ndarray) -> float:
    """Signed volume of the surface with every boundary loop closed by a fan."""
    from ..kernels import topology

    vol = topology.signed_volume(points, tris)
    for loop in topology.boundary_loops(tris):
        loop = np.asarray(loop, np.int64)
        c = points[loop].mean(0)
        a, b = points[loop], points[np.roll(loop, -1)]
        # boundary halfedge a->b is used by a triangle; the fan uses b->a
        vol += float(np.einsum("ij,ij->i", b, np.cross(a, np.broadcast_to(c, a.shape))).sum()) / 6.0
    return vol


def _orient(s: Surface, inward_components: Callable[[np.ndarray], bool] | None = None) -> Surface:
    """Orient every component consistently and outward (fan-closed volume > 0),
    or inward for the components ``inward_components(points_of_component)`` names."""
    import igl

    from ..kernels import topology

    ff, _ = igl.bfs_orient(np.ascontiguousarray(s.triangles, np.int64))
    tris = np.ascontiguousarray(ff, np.int64)
    n, lab = topology.triangle_components(s.n_points, tris)
    for k in range(n):
        sel = lab == k
        vol = _fan_closed_volume(s.points, tris[sel])
        want_inward = bool(inward_components and inward_components(s.points[unique_sorted(tris[sel])]))
        if (vol < 0) != want_inward:
            tris[sel] = tris[sel][:, [0, 2, 1]]
    s.triangles = tris
    return s


# ----------------------------------------------------------------- checking

def _check(s: Surface, name: str, closed: bool, outward: bool = True, defects: tuple[str, ...] = ()) -> Surface:
    """Every default check (and ``closed`` where promised) except the ``defects``
    the sample carries on purpose; minimum triangle quality :data:`MIN_QUALITY`."""
    from ..kernels.quality import triangle_quality
    from ..validate import DEFAULT_CHECK, failures

    reqs = [r for r in DEFAULT_CHECK
            if r != "no_inverted" and (outward or r != "outward") and r not in defects] + ["tags"]
    if closed:
        reqs.append("closed")
    probs = failures(s, reqs)
    if not closed:
        from ..kernels import topology

        if not (topology.edge_info(s.triangles).counts == 1).any():
            probs.append("surface is closed but should be open")
    q = float(triangle_quality(s.points, s.triangles).min())
    if q < MIN_QUALITY:
        probs.append(f"minimum triangle quality {q:.3f} < {MIN_QUALITY}")
    if probs:
        raise MeshError(f"sample {name}: generated surface fails its check: {probs[0]}",
                        hint="try another --size or less extreme shape parameters")
    s.field_data["sample"] = name
    return s


def _positive(name: str, **vals) -> None:
    for k, v in vals.items():
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"sample {name}: {k} must be a positive number (got {v})")


# ------------------------------------------------------------------ the record

@dataclass(frozen=True)
class Sample:
    """One entry of ``cardiomesh sample``: its generator and what it promises.

    ``kind`` is ``"surface"`` (the generator returns a :class:`Surface`) or
    ``"volume"`` (a :class:`~cardiomesh_cli.mesh.VolumeMesh`).  ``defects`` names
    the :mod:`cardiomesh_cli.validate` checks that the sample fails *on purpose*
    (segmentation-like samples carry the defects real data has); a clean sample
    has none, and ``cardiomesh sample`` checks every other requirement before it
    writes.  ``closed`` says whether the surface (or the volume's boundary) is
    closed.
    """

    name: str
    function: Callable[..., Any]
    summary: str
    closed: bool
    tags: dict[int, str]
    kind: str = "surface"
    defects: tuple[str, ...] = ()
    group: str = "parametric"

    def parameters(self) -> dict[str, float | int]:
        """Parameter name -> default."""
        return {k: p.default for k, p in inspect.signature(self.function).parameters.items()}
