"""cardiomesh extract: the surface of chosen tags (from a volume mesh's boundary
faces or from a surface), e.g. the inner surfaces of a multi-chamber mesh from
which a conforming fluid mesh is generated."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def extract_tags(mesh, tags: list[int] | None = None, volume_tags: list[int] | None = None,
                 exclude_tags: list[int] | None = None):
    """Sub-surface made of the faces with ``tags`` (all faces when None).

    For a volume mesh, ``volume_tags`` instead selects the boundary of the union
    of those volume regions (interfaces between them and the rest included),
    oriented out of the selected regions; the faces keep the mesh's face tag
    where one exists and get the neighbouring volume tag otherwise."""
    import numpy as np

    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.mesh import Surface

    if exclude_tags:
        s = extract_tags(mesh, tags, volume_tags)
        return s.select_cells(~np.isin(s.with_tags_or(0), exclude_tags))
    if isinstance(mesh, Surface):
        if volume_tags:
            raise InputError("--volume-tags needs a volume mesh")
        if tags:
            keep = np.isin(mesh.with_tags_or(0), tags)
            return mesh.select_cells(keep)
        return mesh.copy()
    if mesh.cell_type != "tetra":
        raise InputError("extract works on tetrahedral meshes (boundary triangles)")
    if volume_tags:
        vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(mesh.n_cells, np.int32)
        sel = np.isin(vt, volume_tags)
        faces, _ = topology.tet_boundary_faces(mesh.cells[sel])
        ftags = np.zeros(len(faces), np.int32)
        if mesh.n_faces and mesh.face_tags is not None:
            # match the region's boundary faces to the tagged faces by their vertex sets
            both = np.vstack([np.sort(mesh.faces, axis=1), np.sort(faces, axis=1)])
            _, inv = np.unique(both, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            lut = np.zeros(inv.max() + 1, np.int32)
            lut[inv[:mesh.n_faces]] = mesh.face_tags
            seen = np.zeros(inv.max() + 1, bool)
            seen[inv[:mesh.n_faces]] = True
            q = inv[mesh.n_faces:]
            ftags = np.where(seen[q], lut[q], 0).astype(np.int32)
        s = Surface(mesh.points, faces, ftags, dict(mesh.point_data))
        if tags:
            s = s.select_cells(np.isin(s.tags, tags), compact=False)
        return s.select_cells(np.ones(s.n_cells, bool))
    if not mesh.n_faces:
        raise InputError("the volume mesh has no boundary faces to extract")
    s = Surface(mesh.points, mesh.faces, mesh.face_tags, dict(mesh.point_data), dict(mesh.face_data))
    keep = np.isin(s.with_tags_or(0), tags) if tags else np.ones(s.n_cells, bool)
    return s.select_cells(keep)


def command(
    input: InputFile,
    output: Output,
    tags: Annotated[Optional[str], typer.Option("--tags", help="Comma-separated surface tags to keep (default: all boundary faces).")] = None,
    volume_tags: Annotated[Optional[str], typer.Option("--volume-tags", help="Comma-separated volume tags: extract the boundary of these regions of a tetrahedral mesh instead.")] = None,
    exclude_tags: Annotated[Optional[str], typer.Option("--exclude-tags", help="Comma-separated tags to leave out (e.g. remove a valve-orifice tag to reopen it).")] = None,
    require_closed: Annotated[bool, typer.Option("--require-closed", help="Refuse to write the result unless it is a closed surface (e.g. to mesh it next).")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Extract the surface made of the chosen tags: from a volume mesh its boundary
    faces (or the boundary of chosen volume regions), from a surface a sub-surface
    (--exclude-tags removes tags, e.g. to reopen an orifice).  Points are
    compacted; tags and point arrays are kept."""
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_mesh, parse_int_list, require_tags_exist, save

    from cardiomesh_cli.errors import MeshError
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.validate import failures

    mesh = load_mesh(input, tags_array)
    t = parse_int_list(tags, "--tags")
    vt = parse_int_list(volume_tags, "--volume-tags")
    ex = parse_int_list(exclude_tags, "--exclude-tags")
    require_tags_exist(mesh, t + vt + ex, input)
    try:
        surf = extract_tags(mesh, t or None, vt or None, ex or None)
    except InputError as exc:
        if exc.path is None:
            raise InputError(exc.message, input, exc.hint) from None
        raise
    if surf.n_cells == 0:
        raise InputError("nothing to extract: no faces with the chosen tags", input)
    reqs = ["manifold"] + (["closed"] if require_closed else [])
    if isinstance(mesh, Surface) and failures(surf, ["manifold"]):
        inherited = failures(mesh, ["manifold"])
        if inherited:
            raise MeshError(f"{inherited[0]}; the extracted part keeps it", input,
                            hint="leave the offending tags out with --exclude-tags, or run 'cardiomesh repair'")
    save(surf, output, inputs=[input], force=force, tags_array=tags_array, require=reqs)


plugin = Plugin(path="extract", summary="Extract the surface of chosen tags (boundary faces or a sub-surface).",
                command=command, function=extract_tags,
                requires={"input": ("mesh", "finite")})  # the input's defects are named as the input's
