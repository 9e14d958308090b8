"""What the tag commands share: their options, the error mapping, loading and saving."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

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


#: what every tag command needs of its input surface
TAGGED_INPUT = {"input": ("surface", "finite", "no_degenerate", "manifold")}
#: simple-array and constant keep every point and triangle bit for bit (only the tags change,
#: tests/test_checks_proportional.py): they need no topology, and their output has every
#: property its input had, so neither is checked (a non-manifold segmentation can be tagged)
RETAG_INPUT = {"input": ("surface", "finite")}


def names_input(fn):
    """Errors raised by the algorithms name the input file and the options
    (``options.reporting``; ``exclude`` is ``--exclude-tags``, ``sigma`` ``--value``,
    ``value_range`` ``--range``, ``inside_point`` ``--inside``, ``smooth`` and ``relax``
    ``--smooth-iterations`` and ``--relax-iterations``, ``reference`` ``--distance-to``)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from cardiomesh_cli.options import reporting, tune_process

        tune_process()  # the tag commands multiply no large matrices

        with reporting(kwargs.get("input"), exclude="--exclude-tags", sigma="--value", value_range="--range",
                       inside_point="--inside", smooth="--smooth-iterations", relax="--relax-iterations",
                       reference="--distance-to"):
            return fn(*args, **kwargs)

    return wrapper


def load(input, tags_array, exclude, need_tags=False):
    """The input surface and the excluded tags (checked to exist)."""
    from cardiomesh_cli.options import load_surface, parse_int_list, require_tags_exist

    ex = parse_int_list(exclude, "--exclude-tags")
    s = load_surface(input, tags_array, need_tags=need_tags or bool(ex))
    require_tags_exist(s, ex, input)
    return s, ex


def field(s, array, distance_to, signed, tags_array):
    """(f, name) from --array or --distance-to (the reference file loaded here)."""
    from cardiomesh_cli.algorithms.surface_tagger import tagging_field

    ref = distance_to  # with --array too, the algorithm refuses the pair before it is used
    if distance_to is not None and array is None:
        from cardiomesh_cli.reference import load_reference

        ref = load_reference(distance_to, tags_array, signed=signed)
    return tagging_field(s, array, ref, signed)


def save(s, out, input, output, force, tags_array, extra_inputs=(), retag=False, subdivided=False):
    """Print the area of every tag and save what the input's properties require
    (``retag``: ``out`` has ``s``'s points and triangles, nothing more to check;
    ``subdivided``: ``out`` is a conforming subdivision of ``s``, each triangle split
    in its own plane with new points on its edges only, which keeps the input's
    manifoldness, orientation and closedness, so only its new triangles' areas are
    checked, tests/test_checks_proportional.py)."""
    from cardiomesh_cli.algorithms.surface_tagger import output_requirements
    from cardiomesh_cli.console import info, is_quiet
    from cardiomesh_cli.kernels.levelset import unique_sorted
    from cardiomesh_cli.options import save as save_mesh

    if not is_quiet():   # the message only (--quiet: nothing to compute)
        from cardiomesh_cli.validate import SurfaceFacts

        # the output's areas as its check computes them (``SurfaceFacts``: computed once,
        # or the input's when the triangles and points are the input's)
        a = SurfaceFacts.of(out).triangle_areas
        parts = ", ".join(f"{int(t)}: {int((out.tags == t).sum())} triangles / area {a[out.tags == t].sum():.6g}"
                          for t in unique_sorted(out.tags))
        info(f"tags {parts}")
    save_mesh(out, output, inputs=[input, *[p for p in extra_inputs if p is not None]], force=force,
              tags_array=tags_array, require=() if retag else ("no_degenerate",) if subdivided else output_requirements(s))
