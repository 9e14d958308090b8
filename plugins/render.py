"""cardiomesh render: a picture of a mesh, off-screen (no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import InputFile, TagsArray


def render_mesh(mesh, output=None, **kw):
    """Render an in-memory mesh; returns the RGB image (and writes a PNG when ``output`` is given)."""
    from cardiomesh_cli.render import render

    return render(mesh, output, **kw)


def command(
    input: InputFile,
    output: Annotated[Path, typer.Option("--output", "-o", help="Output picture (.png).")],
    color: Annotated[str, typer.Option("--color", help="What colours the mesh: 'tags' (fixed categorical colour per tag, with a legend), 'none', 'fiber' (the fibre directions of 'cardiomesh fibers' as line glyphs about one edge long, on the drawn or --clip'ped mesh, coloured red/green/blue by their x/y/z component), or the name of a point or cell array (viridis, with a colour bar; vectors by magnitude).")] = "tags",
    view: Annotated[str, typer.Option("--view", help="Camera direction: iso, front (looking along +y), back, left, right (along -x), top (looking down -z), bottom.")] = "iso",
    edges: Annotated[bool, typer.Option("--edges", help="Draw the element edges.")] = False,
    clip: Annotated[Optional[str], typer.Option("--clip", metavar="X,Y,Z:NX,NY,NZ", help="Keep only the side (x - X)·N <= 0 of a plane through X,Y,Z (file units) with normal N; a volume mesh shows its whole cut elements, coloured by volume tag.")] = None,
    size: Annotated[str, typer.Option("--size", metavar="W,H", help="Picture size in pixels.")] = "800,600",
    no_legend: Annotated[bool, typer.Option("--no-legend", help="Leave out the tag legend / colour bar.")] = False,
    title: Annotated[Optional[str], typer.Option("--title", help="Text drawn in the upper-left corner.")] = None,
    tags_array: TagsArray = None,
):
    """Render a surface or volume mesh to a PNG picture, off-screen.

    Tags get the same colour in every picture (tag t takes colour t mod 20 of a
    categorical palette).  Works with no display (VTK renders through EGL or OSMesa).
    """
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_mesh
    from cardiomesh_cli.render import parse_clip, parse_size, render

    if output.suffix.lower() != ".png":
        raise InputError("the picture must be a .png file", output)
    from cardiomesh_cli import provenance
    from cardiomesh_cli.options import write_with_sidecar

    mesh = load_mesh(input, tags_array)
    clip_planes, picture_size = parse_clip(clip), parse_size(size)

    def _write():
        render(mesh, output, color=color, view=view, edges=edges, clip=clip_planes,
               size=picture_size, legend=not no_legend, title=title)
        return [output]
    write_with_sidecar(output, _write, provenance.record([input], output=output))
    from cardiomesh_cli.console import info

    info(f"wrote {output}")


plugin = Plugin(path="render", summary="Render a mesh to a PNG off-screen: by tag, by array, clipped, from a chosen view.",
                command=command, function=render_mesh, requires={"input": ("mesh",)})
