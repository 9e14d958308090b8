"""cardiomesh tag ...: the surface-tagger (Section 2.2) without a window.

simple-array, clip-array and harmonic-array tag by a point array f and a cut-off
σ (or f computed on the fly as the distance to a reference with
``--distance-to``); connectivity splits each tag into its connected parts; draw
tags the region enclosed by a loop of control points; constant tags everything.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

ArrayOpt = Annotated[Optional[str], typer.Option("--array", help="Point array f that defines the tags (scalar, one value per point).", show_default=False)]
DistanceTo = Annotated[Optional[Path], typer.Option("--distance-to", help="Instead of --array: f = distance (file units, e.g. mm) from every point to this reference surface or polyline file (VTP lines, e.g. from 'cardiomesh rings', or a CSV of X,Y,Z).", show_default=False)]
Signed = Annotated[bool, typer.Option("--signed", help="With --distance-to a surface: signed distance, positive outside and negative inside the reference.")]
Value = Annotated[Optional[float], typer.Option("--value", help="Cut-off σ, in the units of f (mm for a distance): the new tag is where f <= σ (f >= σ with --invert).", show_default=False)]
Range = Annotated[Optional[tuple[float, float]], typer.Option("--range", help="A B instead of --value: the new tag is where A <= f <= B (simple-array, clip-array).", show_default=False)]
InsideTag = Annotated[int, typer.Option("--inside-tag", help="Tag of the new region (f <= σ).")]
OutsideTag = Annotated[Optional[int], typer.Option("--outside-tag", help="Tag given to the rest of the (non-excluded) surface; default: keep the existing tags, or 1 on an untagged surface.", show_default=False)]
Invert = Annotated[bool, typer.Option("--invert", help="Tag the side where f >= σ (outside the range with --range) instead.")]
Exclude = Annotated[Optional[str], typer.Option("--exclude-tags", help="T1,T2,...: run on the surface without these tags and merge them back unchanged.", show_default=False)]
SaveArray = Annotated[Optional[str], typer.Option("--save-array", help="Also write f (updated on moved or new points; exactly σ on the cut) as this point array.", show_default=False)]


# --------------------------------------------------------------------------- helpers

def _names_input(fn):
    """Errors raised by the algorithms name the input file and the options
    (``options.reporting``; ``exclude`` is ``--exclude-tags``, ``sigma`` ``--value``,
    ``value_range`` ``--range``, ``inside_point`` ``--inside``)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from cardiomesh_cli.options import reporting

        with reporting(kwargs.get("input"), exclude="--exclude-tags", sigma="--value", value_range="--range",
                       inside_point="--inside"):
            return fn(*args, **kwargs)

    return wrapper


def _load(input, tags_array, exclude, need_tags=False):
    from cardiomesh_cli.options import load_surface, parse_int_list, require_tags_exist

    ex = parse_int_list(exclude, "--exclude-tags")
    s = load_surface(input, tags_array, need_tags=need_tags or bool(ex))
    require_tags_exist(s, ex, input)
    return s, ex


def _array(s, input, array, distance_to, signed, tags_array):
    """(f, name) from --array or --distance-to."""
    from cardiomesh_cli.errors import InputError

    if (array is None) == (distance_to is None):
        raise InputError("give exactly one of --array NAME or --distance-to REF")
    if array is not None:
        if signed:
            raise InputError("--signed goes with --distance-to")
        import numpy as np

        from cardiomesh_cli.options import require_point_array

        if array in s.point_data:
            a = np.asarray(s.point_data[array])
            if a.dtype.kind not in "fiub":
                raise InputError(f"point array {array!r} is not numeric ({a.dtype})", input)
        return require_point_array(s, array, input), array
    from cardiomesh_cli.reference import load_reference

    ref = load_reference(distance_to, tags_array, signed=signed)
    d, _ = ref.distance(s.points, signed=signed)
    return d, "distance"


def _requirements(s):
    """What the output must keep of the input: manifold, no degenerate triangles,
    and orientation / closedness when the input had them."""
    from cardiomesh_cli.validate import failures_each

    kept = failures_each(s, ("oriented", "closed"))
    return ["manifold", "no_degenerate"] + [r for r, problems in kept.items() if not problems]


def _report(s, out):
    from cardiomesh_cli.console import info
    from cardiomesh_cli.kernels.topology import triangle_areas

    a = triangle_areas(out.points, out.triangles)
    from cardiomesh_cli.kernels.levelset import unique_sorted

    parts = ", ".join(f"{int(t)}: {int((out.tags == t).sum())} triangles / area {a[out.tags == t].sum():.6g}"
                      for t in unique_sorted(out.tags))
    info(f"tags {parts}")


def _save(s, out, input, output, force, tags_array, extra_inputs=()):
    from cardiomesh_cli.options import save

    _report(s, out)
    save(out, output, inputs=[input, *[p for p in extra_inputs if p is not None]], force=force,
         tags_array=tags_array, require=_requirements(s))


# --------------------------------------------------------------------------- simple-array

@_names_input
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

    s, ex = _load(input, tags_array, exclude_tags)
    f, name = _array(s, input, array, distance_to, signed, tags_array)
    out = simple_array(s, f, value, value_range=range_, inside_tag=inside_tag, outside_tag=outside_tag,
                       invert=invert, exclude=ex, name=name)
    if save_array:
        out.point_data[save_array] = f
    _save(s, out, input, output, force, tags_array, [distance_to])


# --------------------------------------------------------------------------- clip-array

@_names_input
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
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.algorithms.surface_tagger import clip_array

    if not 0 <= snap < 0.5:
        raise InputError(f"--snap {snap:g}: must be in [0, 0.5)")
    s, ex = _load(input, tags_array, exclude_tags)
    f, name = _array(s, input, array, distance_to, signed, tags_array)
    out = clip_array(s, f, value, value_range=range_, inside_tag=inside_tag, outside_tag=outside_tag,
                     invert=invert, exclude=ex, name=name, snap=snap,
                     store_as=save_array or (array if array else None))
    if remesh_size is not None and not remesh_size > 0:
        raise InputError(f"--remesh-size {remesh_size:g}: must be positive")
    if remesh:
        import numpy as np

        from cardiomesh_cli.kernels.quality import edge_lengths
        from cardiomesh_cli.algorithms.remeshing import remesh_surface

        h = remesh_size if remesh_size is not None else float(np.median(edge_lengths(s.points, s.triangles)))
        out = remesh_surface(out, h)
    _save(s, out, input, output, force, tags_array, [distance_to])


# --------------------------------------------------------------------------- harmonic-array

@_names_input
def harmonic_array_command(
    input: InputFile,
    output: Output,
    array: ArrayOpt = None,
    distance_to: DistanceTo = None,
    signed: Signed = False,
    value: Value = None,
    radius: Annotated[Optional[float], typer.Option("--radius", metavar="LENGTH", help="Buffer radius ρ (file units, e.g. mm): points farther than ρ from the tag boundary do not move. Default: 3 median edge lengths of the boundary.", show_default=False)] = None,
    smooth_iterations: Annotated[int, typer.Option("--smooth-iterations", help="Damped smoothing passes of the moved buffer points (kept on the input surface, accepted only while the worst triangle improves); 0 = the paper's plain harmonic map.")] = 5,
    min_quality_ratio: Annotated[float, typer.Option("--min-quality-ratio", help="Refuse to write when the worst triangle quality (4√3·area/Σ edge², 1 = equilateral) falls below this fraction of the input's; 0 = never refuse.")] = 0.5,
    relax_iterations: Annotated[int, typer.Option("--relax-iterations", help="Passes that even out the boundary points along the exact level curve (they stay on it) before the harmonic extension; 0 = the paper's closest points.")] = 5,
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
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import InputError, OutputRefused
    from cardiomesh_cli.algorithms.surface_tagger import harmonic_array

    if radius is not None and not radius > 0:
        raise InputError(f"--radius {radius:g}: must be positive")
    if smooth_iterations < 0 or relax_iterations < 0:
        raise InputError("--smooth-iterations and --relax-iterations must be >= 0")
    s, ex = _load(input, tags_array, exclude_tags)
    f, name = _array(s, input, array, distance_to, signed, tags_array)
    out, hi = harmonic_array(s, f, value, radius=radius, inside_tag=inside_tag, outside_tag=outside_tag,
                             invert=invert, exclude=ex, name=name, store_as=save_array or array,
                             smooth=smooth_iterations, relax=relax_iterations)
    info(f"moved {hi.moved_points} points (ring {hi.ring_points}, freed by the fixing-point correction "
         f"{hi.freed_points}), buffer radius {hi.radius:.4g}, largest move {hi.max_displacement:.4g}; "
         f"min triangle quality {hi.min_quality_in:.3f} -> {hi.min_quality_out:.3f}")
    if hi.min_quality_out <= 0:
        raise OutputRefused("result not written: a triangle collapsed", output,
                            hint="use a larger --radius or a value σ farther from the mesh size")
    if hi.min_quality_out < min_quality_ratio * hi.min_quality_in:
        raise OutputRefused(f"result not written: the worst triangle quality fell from {hi.min_quality_in:.3f} "
                            f"to {hi.min_quality_out:.3f} (below --min-quality-ratio {min_quality_ratio:g})", output,
                            hint="σ may be finer than the mesh (use clip-array), or try a larger --radius")
    _save(s, out, input, output, force, tags_array, [distance_to])


# --------------------------------------------------------------------------- connectivity

@_names_input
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
    from cardiomesh_cli.console import info
    from cardiomesh_cli.algorithms.surface_tagger import connectivity

    s, ex = _load(input, tags_array, exclude_tags)
    out, mapping = connectivity(s, offset, ex)
    for t, parts in mapping.items():
        if len(parts) > 1:
            info(f"tag {t}: {len(parts)} parts -> tags {', '.join(map(str, parts))}")
    _save(s, out, input, output, force, tags_array)


# --------------------------------------------------------------------------- draw

@_names_input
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
    import numpy as np

    from cardiomesh_cli.console import info
    from cardiomesh_cli.kernels.polylines import read_polylines
    from cardiomesh_cli.options import parse_point
    from cardiomesh_cli.algorithms.surface_tagger import draw_region

    s, ex = _load(input, tags_array, exclude_tags)
    pts, segs, _ = read_polylines(loop)
    order = np.unique(segs.ravel(), return_index=True)[1]
    cp = pts[np.unique(segs.ravel())[np.argsort(order)]] if len(segs) else pts
    if len(cp) > 1 and np.allclose(cp[0], cp[-1]):
        cp = cp[:-1]
    seed = parse_point(inside, "--inside") if inside else None
    out, di = draw_region(s, cp, seed, inside_tag=inside_tag, outside_tag=outside_tag, exclude=ex)
    info(f"loop of {di['loop_points']} surface points through {len(cp)} control points; tagged area {di['area']:.6g}")
    _save(s, out, input, output, force, tags_array, [loop])


# --------------------------------------------------------------------------- constant

@_names_input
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

    s, ex = _load(input, tags_array, exclude_tags)
    out = constant(s, inside_tag, ex)
    _save(s, out, input, output, force, tags_array)


#: what every tag command needs of its input surface
TAGGED_INPUT = {"input": ("surface", "finite", "no_degenerate", "manifold")}

simple_array_plugin = Plugin(path="tag.simple-array", summary="Tag by f at triangle barycentres (zig-zag boundary, triangles untouched).",
                             group_help="Create tags on a surface (surface-tagger).",
                             command=simple_array_command, function=lazy("tag_simple_array"), requires=TAGGED_INPUT)
clip_array_plugin = Plugin(path="tag.clip-array", summary="Cut triangles exactly on f = σ and tag one side.",
                           command=clip_array_command, function=lazy("tag_clip_array"), requires=TAGGED_INPUT)
harmonic_array_plugin = Plugin(path="tag.harmonic-array", summary="Move the tag boundary onto f = σ by a harmonic map; same triangles.",
                               command=harmonic_array_command, function=lazy("tag_harmonic_array"), requires=TAGGED_INPUT)
connectivity_plugin = Plugin(path="tag.connectivity", summary="A tag per disconnected part of each tag.",
                             command=connectivity_command, function=lazy("tag_connectivity"), requires=TAGGED_INPUT)
draw_plugin = Plugin(path="tag.draw", summary="Tag the region enclosed by a loop of control points (geodesic paths, no window).",
                     command=draw_command, function=lazy("tag_draw"), inputs=("input", "loop"),
                     requires=TAGGED_INPUT)
constant_plugin = Plugin(path="tag.constant", summary="One tag on the whole (non-excluded) surface.",
                         command=constant_command, function=lazy("tag_constant"), requires=TAGGED_INPUT)
