"""What ``cardiomesh info`` reports about a mesh, as a JSON-ready dict: counts, tags
with their area or volume, arrays with their range, topology, boundary rings,
element quality and defects (the command prints it; this module computes it).

Each fact is computed once and shared: a surface's edge table, components and
self-intersections come from one :class:`~cardiomesh_cli.validate.SurfaceFacts`
that the defect checks use too; a tetrahedral mesh's signed volumes and quality
come from one gather of the corner coordinates
(:func:`~cardiomesh_cli.kernels.quality.tet_volumes_quality`), reused by the
inversion and degeneracy checks, and its face groups (one sort of the 4T face
keys) by the face counts and the conformity check.
"""

from __future__ import annotations

import numpy as np

from .mesh import Surface, VolumeMesh

#: the volume-mesh checks ``info`` reports as defects
VOLUME_DEFECT_CHECKS = ("finite", "no_inverted", "no_degenerate", "no_duplicate_cells", "conforming")


def array_summaries(data: dict, where: str) -> list[dict]:
    """Name, location, dtype, shape and (numeric arrays) the value range of each
    array; the range of a vector array is that of its magnitude."""
    out = []
    for name, a in sorted(data.items()):
        a = np.asarray(a)
        rec = {"name": name, "location": where, "dtype": str(a.dtype), "shape": list(a.shape)}
        if a.dtype.kind in "fiub" and a.size:
            with np.errstate(invalid="ignore"):
                vals = a.astype(float)
                if a.ndim > 1 and a.shape[1] > 1:
                    vals = np.linalg.norm(vals.reshape(len(a), -1), axis=1)
                    rec["range_of"] = "magnitude"
                rec["min"], rec["max"] = float(np.nanmin(vals)), float(np.nanmax(vals))
        out.append(rec)
    return out


def _sums_by_tag(values: np.ndarray, tags: np.ndarray, distinct: np.ndarray, counts: np.ndarray,
                 nan: bool = False) -> list[float]:
    """``values[tags == t].sum()`` (``nansum`` with ``nan``) for each distinct tag in
    one pass, not one pass per tag: a stable sort by tag puts each tag's values
    contiguous in their original order, so each slice sums to the same bits as the
    masked selection."""
    add = np.nansum if nan else np.sum
    if len(distinct) == 1:
        return [float(add(values))]
    v = values[np.argsort(tags, kind="stable")]
    ends = np.cumsum(counts)
    return [float(add(v[e - n:e])) for e, n in zip(ends, counts)]


def _tag_rows(tags: np.ndarray, measure: str | None, values: np.ndarray | None, nan: bool = False) -> list[dict]:
    u, c = np.unique(tags, return_counts=True)
    sums = _sums_by_tag(values, tags, u, c, nan) if values is not None else [None] * len(u)
    return [{"tag": int(t), "cells": int(n), **({measure: s} if values is not None else {})}
            for t, n, s in zip(u, c, sums)]


def describe(mesh, self_intersections: bool = True) -> dict:
    """Everything ``info`` reports, as a JSON-ready dict."""
    from .io.tagnames import get as tag_names
    from .validate import unit_hint

    names = tag_names(mesh)
    b = mesh.bounds()
    diagonal = float(np.linalg.norm(b[1] - b[0]))  # mesh.diagonal(), from the bounds computed once
    d: dict = {"kind": mesh.kind, "points": mesh.n_points,
               "bounds": {"min": b[0].tolist(), "max": b[1].tolist()},
               "diagonal": diagonal, "tags_array": mesh.tags_source}
    d["unit_hint"] = unit_hint(mesh, diagonal)
    finite = bool(np.all(np.isfinite(mesh.points)))
    if isinstance(mesh, Surface):
        d.update(_describe_surface(mesh, finite, self_intersections))
    else:
        d.update(_describe_volume(mesh, finite, diagonal))
    for key in ("tags", "volume_tags"):
        for r in d.get(key) or []:
            if r["tag"] in names:
                r["name"] = names[r["tag"]]
    d["tag_names"] = {str(t): n for t, n in sorted(names.items())}
    return d


def _describe_surface(s: Surface, finite: bool, self_intersections: bool) -> dict:
    from .kernels import topology
    from .kernels.quality import edge_lengths, summary, triangle_quality
    from .kernels.rings import extract_rings
    from .validate import DEFAULT_CHECK, SurfaceFacts, surface_failures

    f = SurfaceFacts(s)
    d: dict = {"cells": {"triangle": s.n_cells}}
    areas = topology.triangle_areas(s.points, s.triangles) if finite else np.full(s.n_cells, np.nan)
    d["area"] = float(np.nansum(areas))
    d["tags"] = _tag_rows(s.tags, "area", areas, nan=True) if s.tags is not None else []
    d["arrays"] = array_summaries(s.point_data, "point") + array_summaries(s.cell_data, "cell")
    ncomp, _ = f.components
    e = f.edges
    n_nonmanifold = int((e.counts > 2).sum())
    n_inconsistent = int(e.inconsistent.sum())
    d["topology"] = {
        "closed": f.closed, "boundary_edges": int((e.counts == 1).sum()),
        "manifold": n_nonmanifold == 0, "nonmanifold_edges": n_nonmanifold,
        "consistently_oriented": n_inconsistent == 0, "inconsistent_edges": n_inconsistent,
        "components": int(ncomp),
        "signed_volume": f.signed_volume if finite else None,
        # the validation's rule (a shell's inner wall, a cavity nested in a closed wall,
        # faces inward: negative volume inside an odd number of closed components)
        "outward": (len(f.misoriented_components) == 0
                    if f.closed and finite and n_inconsistent == 0 and n_nonmanifold == 0 else None),
        "euler_characteristic": int(s.n_points - len(e.counts) + s.n_cells),
    }
    d["rings"] = [r.as_dict() for r in extract_rings(s)] if (e.counts == 1).any() and finite else []
    if finite:
        d["quality"] = {"triangle": summary(triangle_quality(s.points, s.triangles)),
                        "edge_length": summary(edge_lengths(s.points, s.triangles))}
    checks = list(DEFAULT_CHECK)
    if not self_intersections:
        checks.remove("no_self_intersections")
    d["defects"] = surface_failures(s, checks, f)
    if self_intersections and finite and n_nonmanifold == 0:
        d["self_intersections"] = int(len(f.self_intersections))
    else:
        d["self_intersections"] = None
    return d


def _describe_volume(m: VolumeMesh, finite: bool, diagonal: float) -> dict:
    from .kernels import topology
    from .kernels.quality import edge_lengths, hex_scaled_jacobian, summary, tet_volumes_quality
    from .validate import tet_face_counts, volume_failures

    d: dict = {"cells": {m.cell_type: m.n_cells, m.face_type: m.n_faces}}
    tetra = m.cell_type == "tetra"
    vol = None
    if tetra and finite:
        vol, q = tet_volumes_quality(m.points, m.cells)
        absvol = np.abs(vol)
        d["volume"] = float(absvol.sum())
        d["quality"] = {"tetra": summary(q), "edge_length": summary(edge_lengths(m.points, m.cells))}
        del q
    elif finite:
        d["quality"] = {"hex_scaled_jacobian": summary(hex_scaled_jacobian(m.points, m.cells))}
    d["volume_tags"] = (_tag_rows(m.volume_tags, "volume", absvol if vol is not None else None)
                        if m.volume_tags is not None else [])
    if m.face_tags is not None and m.n_faces:
        fa = topology.triangle_areas(m.points, m.faces) if m.face_type == "triangle" and finite else None
        d["tags"] = _tag_rows(m.face_tags, "area", fa)
    else:
        d["tags"] = []
    d["arrays"] = (array_summaries(m.point_data, "point") + array_summaries(m.cell_data, "cell")
                   + array_summaries(m.face_data, "face"))
    d["topology"] = {}
    if tetra:
        n_bf, n_over = tet_face_counts(m)
        d["topology"] = {"boundary_faces_of_tets": n_bf, "nonconforming_faces": n_over}
    d["defects"] = volume_failures(m, list(VOLUME_DEFECT_CHECKS), volumes=vol, diagonal=diagonal)
    d["rings"] = []
    d["self_intersections"] = None
    return d
