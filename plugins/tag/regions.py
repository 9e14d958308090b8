"""cardiomesh tag connectivity | draw | constant: the surface-tagger's region
taggers (Section 2.2): a tag per connected part, the region inside a drawn loop,
one tag everywhere."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

from .common import RETAG_INPUT, TAGGED_INPUT, Exclude, InsideTag, OutsideTag, load, names_input, save


@names_input
def connectivity_command(
    input: InputFile,
    output: Output,
    offset: Annotated[Optional[int], typer.Option("--offset", help="First tag given to the extra parts (the largest part of each tag keeps it); default: one above the largest tag.", show_default=False)] = None,
    exclude_tags: Exclude = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Give each disconnected part (through shared edges) of each tag its own tag
    (Section 2.2, connectivity): e.g. endocardium and epicardium once the valve
    bands separate them."""
    from cardiomesh_cli.algorithms.surface_tagger import connectivity
    from cardiomesh_cli.console import info

    s, ex = load(input, tags_array, exclude_tags)
    out, mapping = connectivity(s, offset, ex)
    for t, parts in mapping.items():
        if len(parts) > 1:
            info(f"tag {t}: {len(parts)} parts -> tags {', '.join(map(str, parts))}")
    save(s, out, input, output, force, tags_array)


@names_input
def draw_command(
    input: InputFile,
    output: Output,
    loop: Annotated[Path, typer.Option("--loop", help="Ordered control points of a closed loop: a CSV of X,Y,Z rows (file units) or a polyline file (VTP/VTK lines).", show_default=False)],
    inside: Annotated[Optional[str], typer.Option("--inside", help="X,Y,Z of a point in the region to tag (file units); default: the smaller side.", show_default=False)] = None,
    inside_tag: InsideTag = 2,
    outside_tag: OutsideTag = None,
    exclude_tags: Exclude = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Tag the region enclosed by a closed loop of control points, traced on the
    surface by shortest paths along its edges (Section 2.2, drawing, without a
    window)."""
    from cardiomesh_cli.algorithms.surface_tagger import draw_region, loop_control_points
    from cardiomesh_cli.console import info
    from cardiomesh_cli.kernels.polylines import read_polylines
    from cardiomesh_cli.options import parse_point

    s, ex = load(input, tags_array, exclude_tags)
    cp = loop_control_points(*read_polylines(loop)[:2])
    seed = parse_point(inside, "--inside") if inside else None
    out, di = draw_region(s, cp, seed, inside_tag=inside_tag, outside_tag=outside_tag, exclude=ex)
    info(f"loop of {di['loop_points']} surface points through {len(cp)} control points; tagged area {di['area']:.6g}")
    save(s, out, input, output, force, tags_array, [loop])


@names_input
def constant_command(
    input: InputFile,
    output: Output,
    inside_tag: Annotated[int, typer.Option("--inside-tag", "--tag", help="The tag given to every (non-excluded) triangle.")] = 2,
    exclude_tags: Exclude = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Tag the whole (non-excluded) surface with one tag (Section 2.2, constant)."""
    from cardiomesh_cli.algorithms.surface_tagger import constant

    s, ex = load(input, tags_array, exclude_tags)
    out = constant(s, inside_tag, ex)
    save(s, out, input, output, force, tags_array, retag=True)


connectivity_plugin = Plugin(path="tag.connectivity", summary="A tag per disconnected part of each tag.",
                             command=connectivity_command, function=lazy("tag_connectivity"), requires=TAGGED_INPUT)
draw_plugin = Plugin(path="tag.draw", summary="Tag the region enclosed by a loop of control points (geodesic paths, no window).",
                     command=draw_command, function=lazy("tag_draw"), inputs=("input", "loop"),
                     requires=TAGGED_INPUT)
constant_plugin = Plugin(path="tag.constant", summary="One tag on the whole (non-excluded) surface.",
                         command=constant_command, function=lazy("tag_constant"), requires=RETAG_INPUT)
