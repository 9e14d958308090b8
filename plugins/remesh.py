"""cardiomesh remesh: size-field driven, tag-preserving surface remeshing (MMG)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


#: what ``--rings`` can do with the open boundary rings
RING_MODES = ("keep", "remesh")


def remesh(surface, size=None, size_array: str | None = None, tags: list[int] | None = None,
           hausdorff: float | None = None, gradation: float | None = 1.3, surface_kind: str = "auto",
           min_quality: float | None = None, rings: str = "keep"):
    """Remesh a surface at a constant size or at the sizes of a point array; ``rings``: keep the
    open boundary rings' vertices exactly, or remesh them along their curves."""
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.algorithms.remeshing import remesh_surface
    from cardiomesh_cli.validate import require_point_array

    if (size is None) == (size_array is None):
        raise InputError("give exactly one of `size` and `size_array`", param=("size", "size_array"))
    _check_rings(rings)
    h = require_point_array(surface, size_array, None) if size_array is not None else size
    if rings == "keep":
        _warn_fine_rings(surface, h)
    return remesh_surface(surface, h, tags=tags or None, hausdorff=hausdorff, gradation=gradation,
                          surface_kind=surface_kind, min_quality=min_quality, keep_rings=rings == "keep")


def _check_rings(rings: str) -> None:
    from cardiomesh_cli.errors import InputError

    if rings not in RING_MODES:
        raise InputError(f"rings {rings!r} is not one of {', '.join(RING_MODES)}", param="rings")


def _warn_fine_rings(surface, h) -> None:
    """A warning when the open boundary rings, kept exactly, have edges under half the size asked
    there: the triangles beside them stay small (a segmentation's jagged cut at --size 4: 5x the
    triangles asked, a quarter of the edges in [h/2, 2h])."""
    import numpy as np

    from cardiomesh_cli import console
    from cardiomesh_cli.kernels.topology import boundary_halfedges
    from cardiomesh_cli.validate import SurfaceFacts

    facts = SurfaceFacts.of(surface)      # the input check's edge table (or watertightness)
    if facts.closed:
        return
    be = boundary_halfedges(surface.triangles, facts.edges)
    if not len(be):
        return
    L = np.linalg.norm(surface.points[be[:, 0]] - surface.points[be[:, 1]], axis=1)
    want = np.asarray(h, np.float64)
    want = want[be[:, 0]] if want.ndim else np.full(len(be), float(want))
    ok = np.isfinite(want) & (want > 0) & np.isfinite(L)     # (bad sizes are refused afterwards)
    if not ok.any():
        return
    ratio = float(np.median(L[ok] / want[ok]))
    if ratio < 0.5:
        console.warn(f"the open boundary rings are kept exactly: their edges are {ratio:.2f} × the size there "
                     f"(median {float(np.median(L)):.3g}), so the triangles beside them stay small; "
                     "--rings remesh resamples them along their curves (for a surface not yet connected to another)")

def command(
    input: InputFile,
    output: Output,
    size: Annotated[Optional[float], typer.Option("--size", metavar="LENGTH", help="Target edge length (file units, e.g. mm), the same everywhere.")] = None,
    size_array: Annotated[Optional[str], typer.Option("--size-array", help="Name of a point array holding the target edge length at each point (file units), e.g. made by 'cardiomesh size ...'.")] = None,
    tags: Annotated[Optional[str], typer.Option("--tags", metavar="T,...", help="Remesh only the triangles with these tags; every other point and triangle stays exactly as it was, so the result still conforms with it.")] = None,
    hausdorff: Annotated[Optional[float], typer.Option("--hausdorff", metavar="LENGTH", help="Largest allowed distance between the new and the input surface (file units; default 0.1 × size). Smaller follows curvature more closely with more triangles.")] = None,
    gradation: Annotated[float, typer.Option("--gradation", help="Largest ratio between the lengths of neighbouring edges (MMG hgrad, ≥ 1; 0 switches gradation off).")] = 1.3,
    surface_kind: Annotated[str, typer.Option("--surface-kind", metavar="auto|smooth|segmentation", help="'segmentation': a staircase surface from a voxel mask (marching cubes): it is first smoothed with its tag borders and creases sharper than 60° (cap borders) kept as curves, so the voxel steps and the zig-zag of jagged borders are gone, then remeshed with the creases as ridges, edges kept within 0.6-1.6 × size and a Hausdorff distance of 0.4 × size, and the triangles left below quality 0.8 are improved by flips, collapses and point moves (see --min-quality); 'smooth': MMG's defaults (ridges above 45°, Hausdorff 0.1 × size); 'auto' (default): segmentation when the curvature changes sign across more than 8 % of the edges, or across more than 5 % of the edges where it is not zero with more than 8 % of the edges bent by over 15° (voxel steps in long straight ridges: a vessel along the scanner's axis).")] = "auto",
    min_quality: Annotated[Optional[float], typer.Option("--min-quality", metavar="Q", help="Target of the local quality pass after MMG: flips, collapses and moves around every triangle whose quality (4√3·area / Σ edge², dimensionless, 1 = equilateral) is below Q, keeping tag borders, rings and creases. Default 0.8, then the 32 worst triangles below 0.9 (a bounded last stage that a given Q leaves out); 0 = no pass; at most 0.95. Higher mends more and costs ~1 ms per triangle below Q.", show_default=False)] = None,
    rings: Annotated[str, typer.Option("--rings", metavar="keep|remesh", help="Open boundary rings: 'keep' (default) keeps their vertices exactly, so the result still fits a surface it was or will be connected along them; 'remesh' resamples them along their curves at the size like any tag border (a segmentation's jagged cut, whose short edges would otherwise keep small triangles beside them).")] = "keep",
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Remesh a triangle surface with MMG to a constant edge length or a per-point
    size field, keeping its tags.

    Each triangle keeps the tag of the region it lies in; borders between tags
    stay curves on the input (within --hausdorff); open boundary rings are kept
    exactly (same vertices), so the result still fits a surface it was or will
    be connected to (--rings remesh resamples them instead).  Point arrays are interpolated onto the new points.  The
    result is checked (manifold, consistently oriented, no degenerate
    triangles, no self-intersections, closed if the input was) before it is
    written.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.kernels import quality
    from cardiomesh_cli.options import load_surface, parse_int_list, require_tags_exist, save

    # MMG aborts on zero-area triangles ("Remeshing failed in MMGS_mmgslib"): refuse them first
    s = load_surface(input, tags_array)
    tag_list = parse_int_list(tags, "--tags")
    if tag_list:
        if not s.has_tags:
            from cardiomesh_cli.errors import InputError

            raise InputError("--tags given but the surface has no tags", input,
                             hint="name the tags array with --tags-array")
        require_tags_exist(s, tag_list, input)
    if gradation is not None and gradation != 0 and gradation < 1:
        from cardiomesh_cli.errors import InputError

        raise InputError(f"--gradation {gradation} is below 1 (give ≥ 1, or 0 for none)")
    if hausdorff is not None and hausdorff <= 0:
        from cardiomesh_cli.errors import InputError

        raise InputError(f"--hausdorff {hausdorff} must be a positive length")
    from cardiomesh_cli.algorithms.remeshing import MAX_MIN_QUALITY, SURFACE_KINDS, staircase_cue

    if min_quality is not None and not 0 <= min_quality <= MAX_MIN_QUALITY:
        from cardiomesh_cli.errors import InputError

        raise InputError(f"--min-quality {min_quality}: give 0 (no quality pass) to {MAX_MIN_QUALITY:g}")

    from cardiomesh_cli.options import reporting

    with reporting(input):
        _check_rings(rings)        # (before the staircase test: the library's own message)
    if surface_kind not in SURFACE_KINDS:
        from cardiomesh_cli.errors import InputError

        raise InputError(f"--surface-kind {surface_kind!r} is not one of {', '.join(SURFACE_KINDS)}")
    if surface_kind == "auto":
        stair, why = staircase_cue(s.points, s.triangles)
        surface_kind = "segmentation" if stair else "smooth"
        if surface_kind == "segmentation":
            console.info(f"segmentation-like (staircase) surface: {why}; smoothed keeping tag borders and "
                         "creases, creases kept as ridges (--surface-kind smooth to override)")
    from cardiomesh_cli.budget import check_budget, estimate_surface
    from cardiomesh_cli.options import require_point_array

    if size_array is not None and size is None:
        values = require_point_array(s, size_array, input)
        if not (values > 0).all():
            from cardiomesh_cli.errors import InputError

            raise InputError(f"size array {size_array!r} has values ≤ 0 (min {values.min():.4g})", input)
        check_budget(estimate_surface(s, size_values=values), max_elements, f"remeshing at the sizes of {size_array!r}", input)
    elif size is not None and size_array is None:
        check_budget(estimate_surface(s, size), max_elements, f"remeshing at --size {size:g}", input)
    from cardiomesh_cli.algorithms.remeshing import result_requirements

    reqs = result_requirements(s)
    with console.step("remeshing"), reporting(input):
        out = remesh(s, size, size_array, tag_list, hausdorff, None if gradation == 0 else gradation, surface_kind,
                     min_quality, rings)
    q = quality.triangle_quality(out.points, out.triangles)
    console.info(f"{s.n_cells} -> {out.n_cells} triangles, minimum quality {float(q.min()):.3f}")
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs)


plugin = Plugin(path="remesh", summary="Remesh a surface to a size or size field with MMG, keeping tags and rings.",
                command=command, function=remesh,
                requires={"input": ('surface', 'finite', 'manifold', 'no_degenerate')})
