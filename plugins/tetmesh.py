"""cardiomesh tetmesh: tetrahedral mesh of a closed tagged surface."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.plugin import VOLUME_GUARANTEES
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray



def tetmesh_surface(surface, size=None, size_array=None, engine="auto", volume_tag=None, threads=1, **kw):
    """Tetrahedra + tagged boundary triangles of a closed surface.

    Returns (VolumeMesh, engine used, notes).  ``size_array`` names a point array
    of the surface holding the target edge length (interpolated inside)."""
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    values = None
    if size_array is not None:
        values = surface.point_data[size_array].astype(float).reshape(-1)
    return tetmesh(surface, size, values, engine, volume_tag, threads=threads, **kw)


def command(
    input: InputFile,
    output: Output,
    size: Annotated[Optional[float], typer.Option("--size", metavar="LENGTH", help="Constant target edge length inside the volume (file units, e.g. mm); next to a surface whose edges are shorter (below 1/1.5 of it) the size grows from the surface's median edge by 0.3 per unit of distance (MMG's gradation 1.3) up to it. Default: the surface's own edge lengths, interpolated inside.")] = None,
    size_array: Annotated[Optional[str], typer.Option("--size-array", help="Point array of the surface holding the target edge length at each vertex (file units); it is interpolated linearly inside the volume.")] = None,
    engine: Annotated[str, typer.Option("--engine", help="auto: conforming when the surface is closed, manifold and free of self-intersections; otherwise repair what can be repaired (as 'cardiomesh repair') and use conforming on the repaired surface, and fTetWild only when repair cannot fix it (the messages say which and why), except for closed components that are each clean and only cross one another (overlapping chambers), which are resolved into a label map instead (see --resolve-overlaps); a surface with sliver triangles (quality below 0.02, e.g. ear-clipped valve caps) is first remeshed at the size, since gmsh would keep every sliver, slowly and with flat tetrahedra, and the tag areas are then checked as below. conforming: gmsh, keeps every input triangle exactly. tetwild: fTetWild, robust on imperfect surfaces; the surface is re-made and its tags transferred from the closest input triangle. Determinism: conforming gives the same bytes for the same input and options with --threads 1 (with more threads gmsh's parallel HXT may order its insertions differently from run to run on large meshes: a different, equally valid mesh; the provenance then records deterministic: false); tetwild does not (fTetWild's tetrahedra differ from run to run, even with --threads 1; the output's provenance records deterministic: false).")] = "auto",
    conforming: Annotated[bool, typer.Option("--conforming", help="Shorthand for --engine conforming.")] = False,
    volume_tag: Annotated[Optional[int], typer.Option("--volume-tag", help="Volume tag of the (first) region; nested or separate closed regions get the next integers. Default: one more than the largest surface tag.")] = None,
    threads: Annotated[int, typer.Option("--threads", min=0, help="Threads for the mesher (0 = all cores; more than the cores is capped at them). The conforming mesh depends on the thread count, and with more than one thread it can differ from run to run on large meshes.")] = 1,
    allow_tag_area_change: Annotated[Optional[float], typer.Option("--allow-tag-area-change", metavar="PCT", help="Largest change of a surface tag's area (percent of the input's area) accepted in the result; above it the command exits 2 without writing. Default 2.")] = None,
    envelope: Annotated[float, typer.Option("--envelope", metavar="FRACTION", min=1e-5, max=0.05, help="fTetWild's envelope: how far its surface may stray from the input, as a fraction of the bounding box diagonal (tetwild engine, and auto's fall-back to it). Larger is faster on badly overlapping surfaces (8 overlapping chambers of a 118 mm whole-heart template at --size 3: > 15 min at 1e-3, 236 s at 5e-3 with --optimize-rounds 20), at the cost of the tags' areas, which are checked as always.")] = 1e-3,
    optimize_rounds: Annotated[int, typer.Option("--optimize-rounds", min=0, max=1000, help="fTetWild's optimisation rounds (count; tetwild engine and auto's fall-back): fewer are faster, with worse tetrahedra.")] = 80,
    resolve_overlaps: Annotated[Optional[float], typer.Option("--resolve-overlaps", metavar="LENGTH", help="Mesh closed chambers that overlap one another (whole-heart templates: each chamber its own closed surface, interpenetrating its neighbours) as one conforming multi-region mesh: each voxel of a grid of this edge length (file units, e.g. mm; about half the --size is a good start) takes the tag of the chamber containing it (winding number ≥ 1/2; where several do, --overlap-priority decides), gaps the chambers enclose go to the nearest one, and the label map's surfaces (one flying-edges surface per tag, 5 Taubin passes, touching tags sharing faces) are meshed one volume per chamber, each interface once. The boundary is then the voxel surface, not the input's triangles; each tag's volume before and after is listed. A chamber is a closed component (its tag: the tag of most of its area). auto does this by itself, at half the size, when repair finds that the only defect is closed components crossing one another; a tag lost on the way (no closed chamber, e.g. an open piece that repair removed) then exits 2 unless --allow-tag-area-change 100.")] = None,
    overlap_priority: Annotated[Optional[str], typer.Option("--overlap-priority", metavar="TAGS", help="Where resolved chambers overlap, the first of these tags (comma-separated, e.g. 1,5,3) wins; tags not listed come after, the chamber of smaller enclosed volume first (the default for all: a small structure poking into a large one stays whole).")] = None,
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Tetrahedral mesh of a closed tagged surface: tetrahedra with volume tags and
    the boundary triangles with the surface tags, in one file (.vtu by default).

    Two engines: conforming (gmsh with discrete entities and a background size
    field; the input triangles are kept exactly, as mesh-connection and a fluid
    mesh conforming to a muscle mesh need) and tetwild (fTetWild; robust on
    imperfect surfaces, but it re-makes the surface: the tags are transferred to
    its boundary faces).  auto repairs a defective surface and uses conforming,
    falling back to tetwild only for what repair cannot fix.  Every surface tag
    must keep its area within 2 % (--allow-tag-area-change), else exit 2.
    Several closed components (nested or side by side) give separate regions,
    each with its own volume tag.  A label map's surfaces (each tag a closed
    surface, touching tags sharing faces, as one flying-edges pass over a
    segmentation gives them) give one volume per tag with every shared face meshed
    once as an interface (its own face tag, listed), auto and conforming alike;
    where the labels' faces cross near a triple line the points there are smoothed
    locally first (said), and when that fails auto meshes the labels apart after
    repair.  Closed chambers that overlap one another (a whole-heart template)
    are resolved into such a label map on a voxel grid first (--resolve-overlaps;
    auto does it by itself, at half the size, instead of falling back to fTetWild,
    whose union would swallow the overlapped parts).  The result is checked (no inverted or
    zero-volume tetrahedra, conforming, every cell tagged) before it is written.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_surface, require_point_array, save

    if conforming:
        if engine not in ("auto", "conforming"):
            raise InputError(f"--conforming contradicts --engine {engine}")
        engine = "conforming"
    if engine not in ("auto", "conforming", "tetwild"):
        raise InputError(f"unknown --engine {engine!r}", hint="auto, conforming or tetwild")
    if size is not None and size_array is not None:
        raise InputError("give --size or --size-array, not both")
    if allow_tag_area_change is not None and not allow_tag_area_change >= 0:
        raise InputError(f"--allow-tag-area-change must be a percentage ≥ 0 (got {allow_tag_area_change})")
    from cardiomesh_cli.algorithms.tetrahedral_meshing import TAG_AREA_TOLERANCE

    tolerance = TAG_AREA_TOLERANCE if allow_tag_area_change is None else allow_tag_area_change / 100.0
    from cardiomesh_cli.algorithms.tetrahedral_meshing import check_parameters
    from cardiomesh_cli.options import reporting

    priority = None
    with reporting(voxel="--resolve-overlaps", priority="--overlap-priority"):  # before reading the file
        check_parameters(size)
        from cardiomesh_cli.algorithms.overlaps import check_voxel, parse_priority

        if resolve_overlaps is not None:
            check_voxel(resolve_overlaps)
            if engine == "tetwild":
                raise InputError("--resolve-overlaps meshes with the conforming engine; --engine tetwild contradicts it")
        priority = parse_priority(overlap_priority)
    s = load_surface(input, tags_array)
    if size_array is not None:
        vals = require_point_array(s, size_array, input)
        if not (vals > 0).all():
            raise InputError(f"size array {size_array!r} has values ≤ 0 (min {vals.min():.4g})", input)
    from cardiomesh_cli.budget import check_budget, estimate_volume

    check_budget(estimate_volume(s, size, vals if size_array is not None else None), max_elements,
                 "tetrahedral meshing" + (f" at --size {size:g}" if size is not None else
                                          f" at the sizes of {size_array!r}" if size_array else " at the surface's edge lengths"), input)
    if resolve_overlaps is not None:
        from cardiomesh_cli.algorithms.overlaps import estimate_elements

        check_budget(estimate_elements(s, resolve_overlaps), max_elements,
                     f"resolving the overlaps at --resolve-overlaps {resolve_overlaps:g}", input)
    if s.tags is None:
        console.warn(f"{input}: no surface tags; the boundary gets tag 1")
    from cardiomesh_cli.algorithms.tetrahedral_meshing import SLIVER_QUALITY
    from cardiomesh_cli.kernels.quality import triangle_quality

    worst = float(triangle_quality(s.points, s.triangles).min()) if s.n_cells and engine == "conforming" else 1.0
    if worst < SLIVER_QUALITY:
        # auto remeshes such a surface first (tetrahedral_meshing.SLIVER_QUALITY)
        console.warn(f"{input}: the surface has sliver triangles (worst quality {worst:.3f}); the conforming "
                     "engine keeps them and may take minutes: remesh it first ('cardiomesh remesh --size H')")
    with console.step(f"tetrahedral meshing of {s.n_cells} triangles"):
        with reporting(input, area_tolerance="--allow-tag-area-change", voxel="--resolve-overlaps",
                       priority="--overlap-priority"):
            m, used, notes = tetmesh_surface(s, size, size_array, engine, volume_tag, threads,
                                             area_tolerance=tolerance, epsilon=envelope,
                                             max_opt_iter=optimize_rounds, overlap_voxel=resolve_overlaps,
                                             overlap_priority=priority, max_elements=max_elements,
                                             on_conforming=None if worst < SLIVER_QUALITY else
                                             (lambda kept: _warn_staircase(kept, input, size)))
    for note in notes:
        console.info(note)
    vt = ", ".join(str(int(t)) for t in sorted(set(m.volume_tags.tolist())))
    console.info(f"{m.n_cells} tetrahedra, {m.n_points} points, {m.n_faces} tagged triangles; volume tags {vt}")
    save(m, output, inputs=[input], force=force, tags_array=tags_array,
         extra={"engine": used, "deterministic": used != "tetwild" and threads == 1})


def _warn_staircase(s, input, size) -> None:
    """A warning when the surface is a segmentation's staircase (as ``remesh --surface-kind auto``
    tells it): the conforming engine keeps its triangles, voxel steps and all, so a coarser
    --size changes only the interior (the 1 mm staircased lv-wall: 18,400 tetrahedra at --size
    1.5 and 18,415 at 3, its steps on the boundary)."""
    from cardiomesh_cli import console
    from cardiomesh_cli.algorithms.remeshing import staircase_cue

    stair, why = staircase_cue(s.points, s.triangles)
    if stair:
        h = f" --size {size:g}" if size is not None else " --size H"
        console.warn(f"{input}: a segmentation-like (staircase) surface ({why}): the conforming engine keeps "
                     f"its triangles, voxel steps and all, so the boundary stays as fine as they are; for a "
                     f"smooth boundary at the size, remesh it first ('cardiomesh remesh IN{h}')")


plugin = Plugin(path="tetmesh", summary="Tetrahedral mesh of a closed tagged surface (gmsh conforming or fTetWild).",
                command=command, function=tetmesh_surface,
                requires={"input": ("surface", "finite")}, guarantees={"output": VOLUME_GUARANTEES})
