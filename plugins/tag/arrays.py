"""cardiomesh tag simple-array | clip-array | harmonic-array: the surface-tagger's
array taggers (Section 2.2).  Each tags by a point array f and a cut-off σ, or f
computed on the fly as the distance to a reference (``--distance-to``)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

from .common import (RETAG_INPUT, TAGGED_INPUT, ArrayOpt, DistanceTo, Exclude, InsideTag, Invert, OutsideTag, Range, SaveArray,
                     Signed, Value, field, load, names_input, save)


@names_input
def simple_array_command(
    input: InputFile,
    output: Output,
    array: ArrayOpt = None,
    distance_to: DistanceTo = None,
    signed: Signed = False,
    value: Value = None,
    range_: Range = None,
    inside_tag: InsideTag = 2,
    outside_tag: OutsideTag = None,
    invert: Invert = False,
    exclude_tags: Exclude = None,
    save_array: SaveArray = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Tag by the value of f at each triangle's barycentre (Section 2.2,
    simple-array): fast, triangles untouched, a zig-zag tag boundary."""
    from cardiomesh_cli.algorithms.surface_tagger import simple_array

    s, ex = load(input, tags_array, exclude_tags)
    f, name = field(s, array, distance_to, signed, tags_array)
    out = simple_array(s, f, value, value_range=range_, inside_tag=inside_tag, outside_tag=outside_tag,
                       invert=invert, exclude=ex, name=name)
    if save_array:
        out.point_data[save_array] = f
    save(s, out, input, output, force, tags_array, [distance_to], retag=True)


@names_input
def clip_array_command(
    input: InputFile,
    output: Output,
    array: ArrayOpt = None,
    distance_to: DistanceTo = None,
    signed: Signed = False,
    value: Value = None,
    range_: Range = None,
    inside_tag: InsideTag = 2,
    outside_tag: OutsideTag = None,
    invert: Invert = False,
    exclude_tags: Exclude = None,
    snap: Annotated[float, typer.Option("--snap", help="Relative tolerance (fraction of an edge): a crossing this close to a vertex puts that vertex on the level (value σ, position kept) instead of creating a sliver; 0 = exact cut (tiny triangles are still avoided).")] = 1e-3,
    remesh: Annotated[bool, typer.Option("--remesh", help="Remesh the result afterwards (MMG), keeping the tags and the new tag boundary as curves.")] = False,
    remesh_size: Annotated[Optional[float], typer.Option("--remesh-size", metavar="LENGTH", help="Target edge length of --remesh (file units, e.g. mm); default: the input's median edge length.", show_default=False)] = None,
    save_array: SaveArray = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Cut the triangles exactly on f = σ and tag one side (Section 2.2,
    clip-array): original vertices bit-exact, one new vertex per crossed edge
    (conforming), the tag boundary exactly on the level; no remeshing unless
    --remesh."""
    from cardiomesh_cli.algorithms.surface_tagger import clip_array

    s, ex = load(input, tags_array, exclude_tags)
    f, name = field(s, array, distance_to, signed, tags_array)
    out = clip_array(s, f, value, value_range=range_, inside_tag=inside_tag, outside_tag=outside_tag,
                     invert=invert, exclude=ex, name=name, snap=snap,
                     store_as=save_array or (array if array else None), remesh=remesh, remesh_size=remesh_size)
    save(s, out, input, output, force, tags_array, [distance_to], subdivided=not remesh)


@names_input
def harmonic_array_command(
    input: InputFile,
    output: Output,
    array: ArrayOpt = None,
    distance_to: DistanceTo = None,
    signed: Signed = False,
    value: Value = None,
    radius: Annotated[Optional[float], typer.Option("--radius", metavar="LENGTH", help="Buffer radius ρ (file units, e.g. mm): points farther than ρ from the tag boundary do not move. Default: 3 median edge lengths of the boundary.", show_default=False)] = None,
    smooth_iterations: Annotated[int, typer.Option("--smooth-iterations", min=0, max=100, help="Damped smoothing passes of the moved buffer points (kept on the input surface, accepted only while the worst triangle improves); 0 = the paper's plain harmonic map; at most 100.")] = 5,
    min_quality_ratio: Annotated[float, typer.Option("--min-quality-ratio", help="Refuse to write when the worst triangle quality (4√3·area/Σ edge², 1 = equilateral) falls below this fraction of the input's; 0 = never refuse.")] = 0.5,
    relax_iterations: Annotated[int, typer.Option("--relax-iterations", min=0, max=100, help="Passes that even out the boundary points along the exact level curve (they stay on it) before the harmonic extension; 0 = the paper's closest points; at most 100.")] = 5,
    inside_tag: InsideTag = 2,
    outside_tag: OutsideTag = None,
    invert: Invert = False,
    exclude_tags: Exclude = None,
    save_array: SaveArray = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Move the points of the zig-zag tag boundary onto the exact level f = σ,
    extend the motion harmonically over a buffer of radius ρ and tag (Section 2.2,
    harmonic-array, steps 1–9 with the fixing-point correction): the same points
    and triangles as the input, a precise tag boundary, no collapsed triangles."""
    from cardiomesh_cli.algorithms.surface_tagger import harmonic_array
    from cardiomesh_cli.console import info

    s, ex = load(input, tags_array, exclude_tags)
    f, name = field(s, array, distance_to, signed, tags_array)
    out, hi = harmonic_array(s, f, value, radius=radius, inside_tag=inside_tag, outside_tag=outside_tag,
                             invert=invert, exclude=ex, name=name, store_as=save_array or array,
                             smooth=smooth_iterations, relax=relax_iterations, min_quality_ratio=min_quality_ratio)
    info(f"moved {hi.moved_points} points (ring {hi.ring_points}, freed by the fixing-point correction "
         f"{hi.freed_points}), buffer radius {hi.radius:.4g}, largest move {hi.max_displacement:.4g}; "
         f"min triangle quality {hi.min_quality_in:.3f} -> {hi.min_quality_out:.3f}")
    save(s, out, input, output, force, tags_array, [distance_to])


simple_array_plugin = Plugin(path="tag.simple-array", summary="Tag by f at triangle barycentres (zig-zag boundary, triangles untouched).",
                             group_help="Create tags on a surface (surface-tagger).",
                             command=simple_array_command, function=lazy("tag_simple_array"), requires=RETAG_INPUT)
clip_array_plugin = Plugin(path="tag.clip-array", summary="Cut triangles exactly on f = σ and tag one side.",
                           command=clip_array_command, function=lazy("tag_clip_array"), requires=TAGGED_INPUT)
harmonic_array_plugin = Plugin(path="tag.harmonic-array", summary="Move the tag boundary onto f = σ by a harmonic map; same triangles.",
                               command=harmonic_array_command, function=lazy("tag_harmonic_array"), requires=TAGGED_INPUT)
