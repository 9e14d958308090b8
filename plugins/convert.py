"""cardiomesh convert: format conversion that keeps tags and arrays."""

from __future__ import annotations

import inspect
from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.io import formats
from cardiomesh_cli.options import Force, InputFile, TagsArray


def convert_mesh(mesh, scale: float = 1.0):
    """Return the mesh unchanged (or scaled): format conversion is done by writing."""
    if scale != 1.0:
        mesh = mesh.copy()
        mesh.points = mesh.points * float(scale)
    return mesh


def command(
    input: InputFile,
    output: Annotated[str, typer.Argument(help=f"Output file; the format follows the extension ({formats.extensions_text()}).", show_default=False)],
    drop_tags: Annotated[bool, typer.Option("--drop-tags", help=f"Allow writing to a format that cannot store tags ({formats.tagless_names()}); the tags are lost.")] = False,
    msh_version: Annotated[str, typer.Option("--msh-version", help="Gmsh MSH version for .msh output: 4.1 or 2.2.")] = "4.1",
    scale: Annotated[float, typer.Option("--scale", metavar="FACTOR", help="Multiply every coordinate by this factor (e.g. 1000 for metres → mm, or mm → µm for openCARP).")] = 1.0,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Convert a mesh between formats, keeping tags (mapped to each format's own
    notion: VTK CellEntityIds, Gmsh physical groups, Medit references, Abaqus
    element sets, openCARP element tags) and arrays where the format has them.
    Tag names (Gmsh $PhysicalNames, Abaqus set names, VTK/XDMF field data, or
    --tag-names 5=BASE,6=ENDO) are written in the output format's own way.

    An unreadable input never produces an output.  A format that cannot store
    tags stops with a message unless --drop-tags is given.
    """
    from cardiomesh_cli.options import load_mesh, save

    if msh_version not in ("2.2", "4.1"):
        from cardiomesh_cli.errors import InputError

        raise InputError(f"--msh-version {msh_version!r}: unknown Gmsh MSH version", hint="use 2.2 or 4.1")
    mesh = load_mesh(input, tags_array)
    mesh = convert_mesh(mesh, scale)
    save(mesh, output, inputs=[input], force=force, tags_array=tags_array,
         drop_tags=drop_tags, msh_version=msh_version)


command.__doc__ = inspect.cleandoc(command.__doc__ or "") + "\n\n" + formats.help_table()

plugin = Plugin(path="convert", summary="Convert between mesh formats, keeping tags and arrays.",
                command=command, function=convert_mesh,
                requires={"input": ("mesh", "finite")})  # the input's defect, named as such (not "OUT: result not written")
