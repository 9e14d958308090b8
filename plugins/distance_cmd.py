"""cardiomesh distance: distance from every point to a surface or a polyline."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def surface_distance(surface, reference, name: str = "distance", signed: bool = False, vector: bool = False):
    """A copy of ``surface`` with point array ``name`` = distance to ``reference``
    (a :class:`cardiomesh_cli.reference.Reference`), and ``name``_vector = closest − point."""
    out = surface.copy()
    d, closest = reference.distance(out.points, signed=signed)
    out.point_data[name] = d
    if vector:
        out.point_data[f"{name}_vector"] = closest - out.points
    return out


def command(
    input: InputFile,
    to: Annotated[Path, typer.Option("--to", help="Reference: a triangle surface (any mesh format), or a polyline file (VTP/VTK lines such as the output of 'cardiomesh rings', or a CSV of ordered X,Y,Z points).", show_default=False)],
    output: Output,
    name: Annotated[str, typer.Option("--name", help="Name of the point array to write (file units, e.g. mm).")] = "distance",
    signed: Annotated[bool, typer.Option("--signed", help="Signed distance to a reference surface: positive outside, negative inside (angle-weighted pseudonormal; the reference must be consistently oriented, outward normals).")] = False,
    vector: Annotated[bool, typer.Option("--vector", help="Also write NAME_vector, the vector from each point to its closest reference point (file units).")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Euclidean distance from every point of the input surface to a reference
    surface or polyline (e.g. valve rings), written as a point array.  Exact
    closest points (libigl AABB for surfaces; KD-tree + exact segment tests for
    polylines), both cores used for large inputs.
    """
    import numpy as np

    from cardiomesh_cli.console import info
    from cardiomesh_cli.reference import load_reference
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_surface, save

    if not name.strip():
        raise InputError("--name must not be empty")
    s = load_surface(input, tags_array)
    ref = load_reference(to, tags_array, signed=signed)
    if signed and ref.kind == "surface":
        from cardiomesh_cli.validate import failures

        if failures(ref.surface, ["closed"]):
            info(f"{to}: reference surface is open; the sign is the side of its normals")
    out = surface_distance(s, ref, name, signed, vector)
    d = out.point_data[name]
    info(f"{name}: distance to the {ref.kind} {to}: min {d.min():.6g}, median {float(np.median(d)):.6g}, max {d.max():.6g}")
    save(out, output, inputs=[input, to], force=force, tags_array=tags_array)


plugin = Plugin(path="distance", summary="Distance from every point to a surface or a polyline (valve rings).",
                command=command, function=surface_distance, inputs=("input", "to"),
                requires={"input": ("surface", "finite")})
