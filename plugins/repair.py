"""cardiomesh repair: fix what can be fixed safely and say what changed."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    min_island_area: Annotated[Optional[float], typer.Option("--min-island-area", help="Remove disconnected pieces smaller than this area (file units squared, e.g. mm²; default 1 % of the total area; 0 keeps every piece).")] = None,
    fin_area: Annotated[Optional[float], typer.Option("--fin-area", help="Remove a sheet with a free border hanging on a non-manifold edge (a fin) when smaller than this area (file units squared; default 5 % of the total area); larger ones are separated instead.")] = None,
    skip_self_intersections: Annotated[bool, typer.Option("--skip-self-intersections", help="Neither fix self-intersections nor test the result for them.")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Fix what segmentations deliver and say what changed, with counts: coincident
    vertices, triangles with a repeated vertex, duplicate and zero-area triangles,
    non-manifold edges and vertices (fins removed, touching pieces separated), tiny
    islands, inconsistent orientation (each piece consistent, closed pieces outward
    by nesting), small self-intersections (crossing triangles replaced by a fill
    remeshed at the local size, tagged as its surroundings); inverted tetrahedra
    of a volume mesh reordered.  Tags are kept.

    What cannot be repaired (non-finite coordinates, a self-intersection too
    large to be local, …) is named and the command exits 2 without writing.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.errors import InputError, MeshError
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.options import load_mesh, save
    from cardiomesh_cli.algorithms.repair import repair_mesh as core
    from cardiomesh_cli.validate import failures

    for name, v in (("--min-island-area", min_island_area), ("--fin-area", fin_area)):
        if v is not None and not v >= 0:
            raise InputError(f"{name} {v} must be an area ≥ 0")
    mesh = load_mesh(input, tags_array)
    pre = failures(mesh, ["finite"])
    if pre:
        raise MeshError(f"cannot repair: {pre[0]}", input)
    kw = {}
    if isinstance(mesh, Surface):
        kw = {"min_island_area": min_island_area, "fin_area": fin_area,
              "self_intersections": not skip_self_intersections}
    with console.step("repairing"):
        fixed, report = core(mesh, **kw)
    reqs = ["manifold", "oriented", "no_degenerate", "no_duplicate_cells", "no_inverted"]
    if not skip_self_intersections:
        reqs.append("no_self_intersections")
    left = failures(fixed, reqs)
    for c in report.changes:
        console.info(f"{input}: {c}")
    if left or report.unfixed:
        raise MeshError("cannot repair: " + "; ".join(report.unfixed + left), input)
    if not report.changes:
        console.info(f"{input}: nothing to repair")
    save(fixed, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="repair", summary="Repair segmentation defects (non-manifold, orientation, islands, self-intersections, duplicates); report changes.",
                command=command, function=lazy("repair"), requires={"input": ("mesh",)})
