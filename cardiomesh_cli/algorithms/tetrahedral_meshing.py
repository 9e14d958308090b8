"""Tetrahedral meshing of a closed tagged surface: gmsh's conforming engine (every
input triangle kept) and fTetWild (robust on imperfect surfaces, tags transferred),
the region detection of a closed surface, size fields and the tag-area check.

Heavy libraries (gmsh, pytetwild, igl) are imported inside the functions."""

from __future__ import annotations

import numpy as np
from ..errors import InputError, MeshError
from ..mesh import Surface, VolumeMesh
from ..kernels.cells import TET_FACES, in_sorted, keys_fit, tet_face_groups, tri_keys, unique_rows
from ..kernels.cells import signed6
from .gmsh_volume import (  # noqa: F401 - the names tetmesh's callers import from here
    SURFACE_SIZE_MATCH, GmshCrashed, _carry_surface_point_data, _gmsh_session, _set_sizes, gmsh_nodes, gmsh_stage,
    run_gmsh,
    size_background, surface_realises_sizes, surface_regions)
from ..kernels.topology import tag_areas, unique_sorted  # noqa: F401 - tag_areas: callers import it from here




def _gmsh_tetrahedra(s, tags, lab, n_comp, parent, size, size_values, volume_tag, optimize, algorithm,
                     threads, size_field, terminal=False):
    """The gmsh part of :func:`conforming_tetmesh` (run in a forked child): node tags,
    coordinates, tetrahedra per region and their volume tags."""
    gmsh = _gmsh_session(terminal)
    try:
        gmsh.model.add("cardiomesh")
        n = s.n_points
        loops = []
        first_entity = None
        ent = 0
        for c in range(n_comp):  # loop over closed components (few)
            surfs = []
            in_c = lab == c
            for t in unique_sorted(tags[in_c]):
                ent += 1
                e = gmsh.model.addDiscreteEntity(2, ent)
                if first_entity is None:
                    first_entity = e
                    gmsh.model.mesh.addNodes(2, e, np.arange(1, n + 1, dtype=np.uint64),
                                             np.ascontiguousarray(s.points, np.float64).ravel())
                tri = s.triangles[in_c & (tags == t)]
                gmsh.model.mesh.addElementsByType(e, 2, [], (tri + 1).astype(np.uint64).ravel())
                surfs.append(e)
            loops.append(gmsh.model.geo.addSurfaceLoop(surfs))
        vol_of_region = []
        for c in range(n_comp):
            children = [loops[j] for j in np.flatnonzero(parent == c)]
            vol_of_region.append(gmsh.model.geo.addVolume([loops[c]] + children))
        gmsh.model.geo.synchronize()
        _set_sizes(gmsh, s, size, size_values, size_field)
        gmsh.option.setNumber("General.NumThreads", int(threads))
        gmsh.option.setNumber("Mesh.Algorithm3D", 10 if algorithm == "hxt" else 1)
        gmsh.option.setNumber("Mesh.Optimize", 1 if optimize else 0)
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:
            if algorithm != "hxt":
                raise MeshError(f"gmsh could not mesh the volume ({' '.join(str(exc).split())[:160]})",
                                hint="try `engine` tetwild", param="engine") from None
            gmsh.model.mesh.clear([(3, v) for v in vol_of_region])
            gmsh.option.setNumber("Mesh.Algorithm3D", 1)
            try:
                gmsh.model.mesh.generate(3)
            except Exception as exc2:
                raise MeshError(f"gmsh could not mesh the volume ({' '.join(str(exc2).split())[:160]})",
                                hint="try `engine` tetwild", param="engine") from None
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        node_tags = np.asarray(node_tags, np.int64)
        coords = np.asarray(coords, np.float64).reshape(-1, 3)
        cells, vtags = [], []
        for r, v in enumerate(vol_of_region):
            et, en = gmsh.model.mesh.getElementsByType(4, v)
            cells.append(np.asarray(en, np.int64).reshape(-1, 4))
            vtags.append(np.full(len(et), volume_tag + r, np.int32))
    finally:
        gmsh.finalize()
    return node_tags, coords, cells, vtags


def _mesh_group(s, tags, lab, n_comp, parent, size, size_values, optimize, algorithm, threads, size_field):
    """gmsh (in a forked child) on the closed components of ``s``: (tets in the numbering
    of ``s``'s points then the new interior points, all point coordinates, the component
    index of each tet's region)."""
    n = s.n_points
    node_tags, coords, cells, vtags = run_gmsh(
        _gmsh_tetrahedra, s, tags, lab, n_comp, parent, size, size_values, 0, optimize, algorithm, threads,
        size_field, what="meshing this surface",
        hint="remesh it first ('cardiomesh remesh --size H'), or try `engine` tetwild")
    coords, remap = gmsh_nodes(node_tags, coords, n, "try `engine` tetwild")
    cells = [remap[c] for c in cells]
    tets = np.concatenate(cells) if cells else np.zeros((0, 4), np.int64)
    vt = np.concatenate(vtags) if vtags else np.zeros(0, np.int64)
    return tets, coords, vt.astype(np.int64)


def conforming_tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
                       volume_tag: int = 1, optimize: bool = True, algorithm: str = "hxt",
                       threads: int = 1, size_field: str = "auto") -> VolumeMesh:
    """Tetrahedra inside a closed, manifold, non-self-intersecting surface, keeping
    every input triangle exactly (gmsh discrete entities + background size field).

    ``size``: constant target edge length; ``size_values``: per-point sizes on the
    surface, interpolated linearly inside; neither: sizes from the surface edges.
    ``size_field`` for ``size_values``: "background" (a gmsh view on the Delaunay
    tetrahedra of the surface points), "surface" (HXT interpolates the surface's own
    edge lengths: the same linear field when the surface was remeshed to the sizes,
    8x faster at 1M tetrahedra) or "auto" (surface when ``surface_realises_sizes``).
    Each closed region (outermost components and the space between a component
    and the ones nested directly inside it) gets its own volume tag
    ``volume_tag``, ``volume_tag + 1``, ...
    """
    tags = s.with_tags_or(1)
    lab, n_comp, parent, depth = surface_regions(s)
    n = s.n_points
    # side-by-side closed components (each with what is nested in it) are meshed one group
    # at a time: in one gmsh model, surfaces a hair apart (a label map's chambers after
    # repair, 0.04 mm) cost its boundary recovery minutes
    root = np.arange(n_comp)
    for _ in range(n_comp):  # the outermost ancestor of each component (nesting depth steps)
        up = parent[root] >= 0
        if not up.any():
            break
        root[up] = parent[root[up]]
    groups = [np.flatnonzero(root == r) for r in unique_sorted(root)]
    if len(groups) == 1:
        tets, coords, vt = _mesh_group(s, tags, lab, n_comp, parent, size, size_values, optimize, algorithm,
                                       threads, size_field)
        parts = [(np.arange(n), tets, coords, volume_tag + vt)]
    else:
        parts = []
        for g in groups:  # loop over groups of components (few)
            inside = np.isin(lab, g)
            used, local = np.unique(s.triangles[inside], return_inverse=True)
            local_comp = np.searchsorted(g, lab[inside])
            local_parent = np.where(parent[g] >= 0, np.searchsorted(g, parent[g]), -1)
            sub = Surface(s.points[used], local.reshape(-1, 3), tags[inside])
            tets, coords, vt = _mesh_group(sub, tags[inside], local_comp, len(g), local_parent, size,
                                           None if size_values is None else size_values[used], optimize,
                                           algorithm, threads, size_field)
            parts.append((used, tets, coords, volume_tag + g[vt]))
    # surface nodes keep their ids 0..n-1; each group's new interior nodes follow
    chunks, all_tets, all_vt, next_id = [], [], [], n
    for used, tets, coords, vt in parts:
        k = len(used)
        ids = np.concatenate([used, next_id + np.arange(len(coords) - k)])
        chunks.append(coords[k:])
        next_id += len(coords) - k
        all_tets.append(ids[tets])
        all_vt.append(vt)
    tets = np.concatenate(all_tets)
    if len(tets) == 0:
        raise MeshError("gmsh produced no tetrahedra", hint="check the surface with 'cardiomesh check', or try `engine` tetwild",
                        param="engine")
    pts = np.concatenate([s.points] + chunks)  # the surface bit-exact, then each group's new points
    vol = signed6(pts, tets)
    flat = np.flatnonzero(np.abs(vol) <= FLAT_TET_FRACTION * float(np.median(np.abs(vol))))
    if len(flat):
        raise _flat_tetrahedra(flat, s)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    out = VolumeMesh(pts, tets, "tetra", np.concatenate(all_vt).astype(np.int32), s.triangles.copy(), tags.copy(),
                     tags_source=s.tags_source)
    _carry_surface_point_data(s, out)
    _check_surface_kept(out, s)
    return out


def _check_surface_kept(out: VolumeMesh, s: Surface) -> None:
    """Every input triangle is a face of the tetrahedra and the tets' boundary is made
    of input triangles only (the surface was kept exactly).  One sort of all faces."""
    if keys_fit(out.n_points):
        u, counts = tet_face_groups(out)  # distinct tet faces, sorted, and their use
        t = s.triangles
        sk = np.sort(tri_keys(t[:, 0], t[:, 1], t[:, 2]))
        missing = int((~in_sorted(sk, u)).sum())
        foreign = int((~in_sorted(u[counts == 1], sk)).sum())
        if missing or foreign:
            raise MeshError(f"the volume mesh does not keep the surface ({missing} input triangles "
                            f"missing, {foreign} boundary faces not in the input)",
                            hint="try `engine` tetwild", param="engine")
        return
    tf = np.sort(out.cells[:, TET_FACES].reshape(-1, 3), axis=1)
    st = np.sort(s.triangles, axis=1)
    n_all, inv, _ = unique_rows(np.concatenate([tf, st]))
    in_tets = np.bincount(inv[:len(tf)], minlength=n_all)
    in_surf = np.bincount(inv[len(tf):], minlength=n_all)
    missing = int((in_tets[inv[len(tf):]] == 0).sum())
    foreign = int(((in_tets == 1) & (in_surf == 0)).sum())
    if missing or foreign:
        raise MeshError(f"the volume mesh does not keep the surface ({missing} input triangles "
                        f"missing, {foreign} boundary faces not in the input)",
                        hint="try `engine` tetwild", param="engine")


# ----------------------------------------------------------------- robust engine (fTetWild)


def region_faces(tets: np.ndarray, vtags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary faces (in one tet) and interfaces between volume tags (each once,
    oriented outward from the tet with the smaller volume tag).  Returns (faces, owner tet)."""
    f = tets[:, [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2]].reshape(-1, 3)
    owner = np.repeat(np.arange(len(tets)), 4)
    n_f, inv, _ = unique_rows(np.sort(f, axis=1))
    counts = np.bincount(inv, minlength=n_f)
    tag_of = vtags[owner]
    # per face group: min and max volume tag
    tmin = np.full(n_f, np.iinfo(np.int64).max)
    tmax = np.full(n_f, np.iinfo(np.int64).min)
    np.minimum.at(tmin, inv, tag_of)
    np.maximum.at(tmax, inv, tag_of)
    boundary = counts[inv] == 1
    interface = (counts[inv] == 2) & (tmin[inv] != tmax[inv]) & (tag_of == tmin[inv])
    keep = boundary | interface
    return f[keep], owner[keep]


def transfer_face_tags(points: np.ndarray, faces: np.ndarray, s: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Tag of the closest input triangle to each face barycentre (libigl AABB).
    Returns (tags, distance of each barycentre to the input surface)."""
    import igl

    bary = points[faces].mean(axis=1)
    sqd, idx, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(bary, np.float64),
                                                  np.ascontiguousarray(s.points, np.float64),
                                                  np.ascontiguousarray(s.triangles, np.int64))
    idx = np.asarray(idx, np.int64).reshape(-1)
    return s.with_tags_or(1)[idx], np.sqrt(np.asarray(sqd).reshape(-1))


def tetwild_tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
                    volume_tag: int = 1, optimize: bool = True, threads: int = 1,
                    max_opt_iter: int = 80, epsilon: float = 1e-3) -> VolumeMesh:
    """Tetrahedra of an imperfect closed surface with fTetWild (robust to holes,
    self-intersections and duplicates; the surface is not kept exactly).  The
    surface tags are transferred to the boundary faces from the closest input
    triangle; nested regions are told apart by winding numbers."""
    import pytetwild


    kw = dict(optimize=bool(optimize or size_values is not None), quiet=True, num_threads=int(threads),
              num_opt_iter=int(max_opt_iter), epsilon=float(epsilon))
    if size is not None:
        kw["edge_length_abs"] = float(size)
    elif size_values is not None:
        bp, bt, bv = size_background(s.points, size_values)
        kw.update(edge_length_abs=float(np.median(size_values)), bg_vertices=np.ascontiguousarray(bp, np.float64),
                  bg_tets=np.ascontiguousarray(bt, np.int32), bg_values=np.ascontiguousarray(bv, np.float64))
    else:
        kw["edge_length_abs"] = float(np.mean(_surface_edge_lengths(s)))
    import os
    import tempfile

    cwd = os.getcwd()
    try:
        # fTetWild writes __tracked_surface.stl into the working folder: run it in a scratch one
        with tempfile.TemporaryDirectory(prefix="cardiomesh-tetwild-") as scratch:
            os.chdir(scratch)
            try:
                V, T = pytetwild.tetrahedralize(np.ascontiguousarray(s.points, np.float64),
                                                np.ascontiguousarray(s.triangles, np.int32), **kw)
            finally:
                os.chdir(cwd)
    except Exception as exc:
        raise MeshError(f"fTetWild failed ({' '.join(str(exc).split())[:160]})") from None
    V = np.asarray(V, np.float64)
    T = np.asarray(T, np.int64).reshape(-1, 4)
    if len(T) == 0:
        raise MeshError("fTetWild produced no tetrahedra (is the surface closed around a volume?)")
    neg = signed6(V, T) < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    # volume tags: the region = the deepest closed component containing the tet
    lab, n_comp, parent, depth = surface_regions(s)
    vt = np.zeros(len(T), np.int64)
    if n_comp > 1:
        import igl

        bary = np.ascontiguousarray(V[T].mean(axis=1), np.float64)
        best = np.full(len(T), -1, np.int64)
        best_depth = np.full(len(T), -1, np.int64)
        for c in range(n_comp):  # loop over components (few)
            F = np.ascontiguousarray(s.triangles[lab == c], np.int64)
            w = np.abs(np.asarray(igl.fast_winding_number(np.ascontiguousarray(s.points, np.float64), F, bary)).reshape(-1))
            hit = (w > 0.5) & (depth[c] > best_depth)
            best[hit], best_depth[hit] = c, depth[c]
        vt = np.maximum(best, 0)
    vtags = (volume_tag + vt).astype(np.int32)
    used = unique_sorted(T)
    remap = np.full(len(V), -1, np.int64)
    remap[used] = np.arange(len(used))
    V, T = V[used], remap[T]
    faces, _ = region_faces(T, vtags)
    ftags, dist = transfer_face_tags(V, faces, s)
    out = VolumeMesh(V, T, "tetra", vtags, faces, ftags, tags_source=s.tags_source)
    out.field_data["_tag_transfer_max_distance"] = float(dist.max()) if len(dist) else 0.0
    return out


def _surface_edge_lengths(s: Surface) -> np.ndarray:
    from ..kernels.topology import edge_info

    e = edge_info(s.triangles).edges
    return np.linalg.norm(s.points[e[:, 0]] - s.points[e[:, 1]], axis=1)


def compare_tag_areas(s: Surface, m: VolumeMesh) -> dict[int, tuple[float, float]]:
    """Per surface tag: (input area, area on the volume mesh's tagged faces)."""
    a_in = tag_areas(s.points, s.triangles, s.with_tags_or(1))
    a_out = tag_areas(m.points, m.faces, m.face_tags) if m.n_faces else {}
    return {t: (a, a_out.get(t, 0.0)) for t, a in a_in.items()}


CONFORMING_REQUIREMENTS = ("finite", "no_degenerate", "closed", "manifold", "no_self_intersections")


#: default largest relative change of a surface tag's area through tetmesh
TAG_AREA_TOLERANCE = 0.02

#: a surface with a triangle worse than this is remeshed before auto's conforming engine:
#: gmsh keeps every sliver, slowly (measured: a 12k-triangle segmentation cavity whose ear-clipped
#: valve caps reach 0.001 took 146 s, and a 14k one 10 s with two flat tetrahedra that fail the
#: output check; remeshed at the size first, 0.2 s)
SLIVER_QUALITY = 0.02
#: a tetrahedron smaller than this fraction of the median volume counts as flat
FLAT_TET_FRACTION = 1e-9


def _remesh_slivers(s: Surface, size, size_values):
    """(surface, size values, note) for auto: ``s`` remeshed at the size when it has sliver
    triangles, else ``s`` as it is (note None)."""
    from ..kernels.quality import edge_lengths, triangle_quality

    if not s.n_cells:
        return s, size_values, None
    worst = float(triangle_quality(s.points, s.triangles).min())
    if worst >= SLIVER_QUALITY:
        return s, size_values, None
    from .. import console
    from .remeshing import _interpolate_point_data, remesh_surface

    h = size if size is not None else (size_values if size_values is not None
                                       else float(np.median(edge_lengths(s.points, s.triangles))))
    with console.step("remeshing the surface first (sliver triangles)"):
        r = remesh_surface(Surface(s.points, s.triangles, s.tags), h)
    if size_values is not None:
        size_values = _interpolate_point_data(Surface(s.points, s.triangles, None, {"h": size_values}), r.points)["h"]
    note = (f"the surface was remeshed first: it had sliver triangles (worst quality {worst:.3f}), which the "
            f"conforming engine would keep, slowly and with flat tetrahedra; {s.n_cells} → {r.n_cells} triangles")
    return r, size_values, note


def _flat_tetrahedra(flat: np.ndarray, s: Surface) -> MeshError:
    """The error for a conforming mesh holding flat tetrahedra: gmsh needs them to keep a
    surface's sliver triangles, and the output check would refuse them as inverted."""
    from ..kernels.quality import triangle_quality

    worst = float(triangle_quality(s.points, s.triangles).min()) if s.n_cells else 1.0
    return MeshError(f"the conforming mesh needs {len(flat)} flat tetrahedra (volume ≈ 0; ids "
                     f"{', '.join(str(int(i)) for i in flat[:3])}) to keep the surface's sliver triangles "
                     f"(worst quality {worst:.3g}); nothing written",
                     hint="remesh the surface first ('cardiomesh remesh --size H'), or use `engine` auto, "
                          "which does so", param="engine")


def check_parameters(size: float | None = None) -> None:
    """The parameters' domain (InputError naming the parameter)."""
    if size is not None and not size > 0:
        raise InputError(f"size must be positive (got {size})", param="size")


def auto_overlap_voxel(s: Surface, size: float | None, size_values: np.ndarray | None) -> float:
    """The voxel auto resolves overlapping chambers at: half the target size (``size``, the
    median of ``size_values``, else the surface's median edge length)."""
    from ..kernels.quality import edge_lengths

    h = size if size is not None else (float(np.median(size_values)) if size_values is not None
                                       else float(np.median(edge_lengths(s.points, s.triangles))))
    return float(f"{0.5 * h:.3g}")


def _check_tags_kept(s: Surface, m: VolumeMesh, changes: list[str], area_tolerance: float | None) -> None:
    """Every tag of the input on the boundary of the overlaps' mesh (their areas change by
    design: the overlapped parts became interfaces), unless ``area_tolerance`` ≥ 1 (any
    change accepted); MeshError otherwise."""
    lost = sorted(set(s.with_tags_or(1).tolist()) - set(m.face_tags.tolist()))
    if lost and (area_tolerance is None or area_tolerance < 1.0):
        why = f" (repair: {'; '.join(changes)})" if changes else ""
        raise MeshError(f"tag {lost[0]} was lost resolving the overlaps{why}: it is no closed chamber; nothing written",
                        hint="extract the closed chambers first ('cardiomesh extract --tags ...'), or accept the "
                             "loss with `area_tolerance` 100", param="area_tolerance")


def _overlaps_instead(s: Surface, size, size_values, volume_tag, optimize, threads, priority, max_elements,
                      problems, notes, changes=()) -> VolumeMesh | None:
    """auto, where it would fall back to fTetWild: when ``s``'s closed components are each
    clean and only cross one another (:func:`overlaps.overlapping_chambers`), the mesh of
    the overlaps resolved into a label map (notes appended); else None."""
    from .overlaps import overlap_tetmesh, overlapping_chambers

    ch = overlapping_chambers(s)
    if ch is None:
        return None
    voxel = auto_overlap_voxel(s, size, size_values)
    if size_values is not None and s.n_points != len(size_values):
        return None
    try:
        m, more, _ = overlap_tetmesh(s, voxel, size, size_values, volume_tag, optimize, threads, priority, ch=ch,
                                     max_elements=max_elements)
    except MeshError as exc:  # an InputError (the priority, the budget) is the user's to fix: exit 2
        notes.append(f"resolving the overlaps of its {len(ch)} closed components at voxel {voxel:g} failed "
                     f"({exc.message})")
        return None
    fixed = f"; repair: {'; '.join(changes)}" if changes else ""
    notes.append(f"engine: conforming on the overlaps resolved (the input had: {problems[0]}{fixed}; its "
                 f"{len(ch)} closed components are each clean and cross only one another, as overlapping chambers do, which repair "
                 "cannot fix and fTetWild would merge into their union; the voxel: half the "
                 + ("size" if size is not None else "median of the size array" if size_values is not None
                    else "median edge length") + ")")
    notes.extend(more)
    return m


def tetmesh(s: Surface, size: float | None = None, size_values: np.ndarray | None = None,
            engine: str = "auto", volume_tag: int | None = None, optimize: bool = True,
            threads: int = 1, area_tolerance: float | None = TAG_AREA_TOLERANCE, repair: bool = True,
            overlap_voxel: float | None = None, overlap_priority: list[int] | None = None,
            max_elements: int | None = None, on_conforming=None,
            **tetwild_options) -> tuple[VolumeMesh, str, list[str]]:
    """Tetrahedral mesh of a closed tagged surface.  Returns (mesh, engine used, notes).

    ``auto`` uses the conforming engine when the surface is closed, manifold and free
    of self-intersections; otherwise it first repairs what can be repaired
    (``cardiomesh_cli.repair``, when ``repair``) and meshes the repaired surface with
    the conforming engine (seconds, the repaired surface kept exactly), and falls
    back to fTetWild (slow, the surface re-made) only when repair cannot fix it; a
    surface with triangles below ``SLIVER_QUALITY`` is remeshed at the size before the
    conforming engine (which would keep the slivers, slowly, with flat tetrahedra that
    the explicit ``engine="conforming"`` refuses with a MeshError); a label map's surfaces
    (``multi_region.label_surfaces``) are meshed one volume per label with shared
    interfaces (``multi_region.label_tetmesh``) by auto and conforming, auto falling back
    to the path above when that fails; closed components that are each clean but cross one
    another (overlapping chambers) are resolved into a label map and meshed so
    (``overlaps.overlap_tetmesh``, on a grid of ``overlap_voxel``, default half the size)
    by auto instead of the fall-back to fTetWild, and always when ``overlap_voxel`` is
    given; the notes say which and why.  Every input tag must then be found on the boundary
    with an area within ``area_tolerance`` (relative; None: only report) of the
    input's, else MeshError (exit 2) and nothing is written.  ``on_conforming``: called with
    the surface just before the conforming engine meshes it keeping its triangles (the input,
    or its repair; not a surface remeshed first, nor one fTetWild or the overlap resolution
    re-makes): the CLI's staircase warning, said only where it holds."""
    from ..validate import failures

    if engine not in ("auto", "conforming", "tetwild"):
        raise InputError(f"unknown engine {engine!r}", hint="auto, conforming or tetwild")
    check_parameters(size)
    if size_values is not None and not np.all(size_values > 0):
        raise InputError("the size array must be positive everywhere")
    if volume_tag is None:
        volume_tag = int(s.tags.max()) + 1 if s.tags is not None and len(s.tags) else 1
    notes = []
    if overlap_voxel is not None:
        from .multi_region import label_surfaces
        from .overlaps import check_priority, check_voxel, overlap_tetmesh

        check_voxel(overlap_voxel)
        check_priority(overlap_priority)
        if engine == "tetwild":
            raise InputError("engine tetwild re-makes the surface; resolving the overlaps meshes with the conforming "
                             "engine", param="engine")
        if label_surfaces(s) is not None:
            raise InputError("voxel: the surface is a label map's already (touching tags share faces), with no "
                             "overlaps to resolve", hint="mesh it without `voxel`", param="voxel")
        m, notes, _ = overlap_tetmesh(s, overlap_voxel, size, size_values, volume_tag, optimize, threads,
                                      overlap_priority, max_elements=max_elements)
        return m, "conforming", notes
    if engine in ("auto", "conforming"):
        from .multi_region import label_surfaces, label_tetmesh

        ls = label_surfaces(s)
        if ls is not None:
            # a label map's surfaces (touching labels share faces): one volume per label
            try:
                if on_conforming is not None:
                    on_conforming(s)
                m, notes = label_tetmesh(s, ls, size, size_values, volume_tag, optimize, threads)
                return m, "conforming", notes
            except MeshError as exc:
                if engine == "conforming":
                    raise
                notes.append(f"one volume per label was not possible ({exc.message}); the labels are meshed apart")
    problems = failures(s, CONFORMING_REQUIREMENTS)
    src = s
    auto = engine == "auto"
    if engine == "auto":
        if not problems:
            engine = "conforming"
            notes.append("engine: conforming (gmsh; the surface is kept exactly)")
        else:
            left = problems
            if repair:
                from .repair import repair_surface

                from .. import console

                with console.step("repairing the surface first"):
                    fixed, report = repair_surface(s)
                left = report.unfixed + failures(fixed, CONFORMING_REQUIREMENTS)
                if not left:
                    src, engine = fixed, "conforming"
                    notes.append(f"engine: conforming after repair (the input had: {problems[0]}; repair: "
                                 + "; ".join(report.changes) + ")")
                    if size_values is not None and fixed.n_points != s.n_points:
                        from .remeshing import _interpolate_point_data

                        size_values = _interpolate_point_data(
                            Surface(s.points, s.triangles, None, {"h": size_values}), fixed.points)["h"]
            if engine == "auto":
                m = _overlaps_instead(fixed if repair else s, size, size_values, volume_tag, optimize, threads,
                                      overlap_priority, max_elements, problems, notes,
                                      report.changes if repair else [])
                if m is not None:
                    _check_tags_kept(s, m, report.changes if repair else [], area_tolerance)
                    return m, "conforming", notes
            if engine == "auto":
                engine = "tetwild"
                notes.append(f"engine: tetwild (fTetWild; the surface is not kept: {problems[0]}"
                             + (f"; repair cannot fix: {left[0]}" if repair else "") + ")")
    elif engine == "conforming" and problems:
        raise MeshError(f"the conforming engine needs a closed, manifold, non-self-intersecting surface: {problems[0]}",
                        hint="repair it ('cardiomesh repair'), or use `engine` auto or tetwild", param="engine")
    from ..console import advance

    note = None
    if engine == "conforming" and auto:
        src, size_values, note = _remesh_slivers(src, size, size_values)
        if note:
            notes = ["engine: conforming (gmsh, on the remeshed surface)" if n.startswith("engine: conforming (gmsh;")
                     else n for n in notes] + [note]
    if engine == "conforming":
        if on_conforming is not None and not note:
            on_conforming(src)
        advance(stage="gmsh (conforming)")
        try:
            m = conforming_tetmesh(src, size, size_values, volume_tag, optimize, threads=threads)
        except GmshCrashed as exc:
            if not auto:
                raise
            engine = "tetwild"
            notes = [n for n in notes if not n.startswith("engine: conforming")]
            notes.append(f"engine: tetwild (fTetWild; {exc.message}; the surface is not kept)")
    if engine != "conforming":
        advance(stage="fTetWild")
        m = tetwild_tetmesh(src, size, size_values, volume_tag, optimize, threads, **tetwild_options)
    worst = None
    for t, (a_in, a_out) in compare_tag_areas(s, m).items():
        if a_out == 0:
            raise MeshError(f"tag {t} was lost by {engine} (no boundary face is closest to it)",
                            hint="use a smaller `size`", param="size")
        rel = (a_out - a_in) / a_in
        if engine == "tetwild" or src is not s:
            notes.append(f"tag {t}: area {a_in:.6g} → {a_out:.6g} ({100 * rel:+.2f}%)")
        if worst is None or abs(rel) > abs(worst[1]):
            worst = (t, rel, a_in, a_out)
    if area_tolerance is not None and worst is not None and abs(worst[1]) > area_tolerance:
        t, rel, a_in, a_out = worst
        raise MeshError(f"tag {t} area changed by {100 * rel:+.1f}% through {engine} ({a_in:.4g} → {a_out:.4g}), "
                        f"more than {100 * area_tolerance:g}%; nothing written",
                        hint="accept a larger change with `area_tolerance`, or repair the surface first",
                        param="area_tolerance")
    return m, engine, notes
