"""cardiomesh sample: parametric idealised cardiac geometries (the generators live
in ``cardiomesh_cli.samples`` so tests and other plugins can call them)."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.samples import PARAMETER_HELP, SAMPLES, describe, generate, resolve_parameters


def _epilog() -> str:
    lines = ["\b", "Geometries (NAME: what; tags; parameters=defaults, lengths in mm):"]
    for name in SAMPLES:
        lines.append("  " + describe(name))
    lines += ["\b", "Parameters:"]
    for k, v in PARAMETER_HELP.items():
        lines.append(f"  {k}: {v}")
    return "\n".join(lines)


def sample_surface(name: str, staircase: float = 0.0, staircase_smoothing: int = 5, **params):
    """The sample ``name`` as a tagged Surface, or VolumeMesh for the volume
    samples (see ``cardiomesh_cli.samples``); ``staircase`` > 0: as a segmentation
    of that voxel size (mm) gives it."""
    return generate(name, staircase=staircase, staircase_smoothing=staircase_smoothing, **params)


def _parse_params(items: list[str] | None) -> dict[str, str]:
    from cardiomesh_cli.errors import InputError

    out = {}
    for item in items or []:
        for part in item.split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                raise InputError(f"--param {part!r} is not KEY=VALUE", hint="e.g. --param r_epi_short=13")
            k, v = part.split("=", 1)
            out[k.strip().replace("-", "_")] = v.strip()
    return out


def command(
    name: Annotated[Optional[str], typer.Argument(help="Geometry: " + ", ".join(SAMPLES) + " (see below, or --list).", show_default=False)] = None,
    output: Annotated[Optional[Path], typer.Option("--output", "-o", help="Output file; the format follows the extension (.vtp, .vtu, .vtk, .msh, .mesh, .stl, .ply, .obj, .off, ...).")] = None,
    size: Annotated[Optional[float], typer.Option("--size", metavar="LENGTH", help="Target triangle edge length in mm (default: the geometry's own, listed below).")] = None,
    param: Annotated[Optional[list[str]], typer.Option("--param", "-p", metavar="KEY=VALUE", help="Shape parameter KEY=VALUE (lengths in mm, angles in degrees); repeat or comma-separate, e.g. -p r_epi_short=13,base=-5. The parameters of each geometry and their defaults are listed below.")] = None,
    staircase: Annotated[float, typer.Option("--staircase", metavar="VOXEL", help="Give a surface sample as a segmentation at this voxel size would (mm; 0 = off, else 0.2-4): its inside voxelised, the staircase surface by flying edges, Taubin-smoothed, tags from the nearest triangle (jagged tag borders; open rings come back jagged).")] = 0.0,
    staircase_smoothing: Annotated[int, typer.Option("--staircase-smoothing", metavar="PASSES", help="Taubin smoothing passes of --staircase (count, 0 to 100; 0 = the raw voxel staircase).")] = 5,
    list_: Annotated[bool, typer.Option("--list", help="List the geometries with their tags and parameters, and exit.")] = False,
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: Annotated[Optional[str], typer.Option("--tags-array", help="Name of the cell array the tags are written to (default CellEntityIds).")] = None,
    drop_tags: Annotated[bool, typer.Option("--drop-tags", help="Allow writing to a format that cannot store tags (STL, PLY, OBJ, OFF); the tags are lost.")] = False,
):
    """Write a sample cardiac geometry, deterministically (the same NAME and
    options give the same bytes): parametric idealised shapes (closed or open
    triangle surfaces in mm, tagged, consistently oriented, manifold, without
    self-intersections, minimum triangle quality 0.3), tagged tetrahedral meshes
    (lv-tets, biv-tets), a multi-chamber heart whose chambers overlap, and
    segmentation-like surfaces (seg-*) that carry, on purpose, the defects
    CT/MR segmentations have (each lists them below).

    lv-endo and lv-epi (same parameters) intersect in one closed curve near the
    base: epi − endo is the LV wall.  lv-open and atrium-open face each other
    across a gap for surface connection.
    """
    from cardiomesh_cli.console import out_console
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import save

    if list_:
        con = out_console()
        for n in SAMPLES:
            con.print(describe(n), markup=False)
        return
    if name is None:
        raise InputError("no geometry NAME given", hint="valid names: " + ", ".join(SAMPLES))
    if name not in SAMPLES:
        raise InputError(f"NAME: unknown sample {name!r}", hint="valid names: " + ", ".join(SAMPLES))
    if output is None:
        raise InputError("no output file given", hint="pass -o OUT.vtp")
    params = _parse_params(param)
    if size is not None:
        params["size"] = size
    resolved = resolve_parameters(name, **params)
    own = resolve_parameters(name, **{k: v for k, v in params.items() if k != "size"}) if size is not None else {}
    if size is not None and float(size) < float(own["size"]):
        # finer than the sample's own size: the surface at its own size gives the area and
        # the estimate scales it (not finer: no more elements than the default, no check)
        from cardiomesh_cli.budget import check_budget, estimate_surface, estimate_volume

        coarse = sample_surface(name, **{**resolved, "size": float(own["size"])})
        if SAMPLES[name].kind == "volume":
            check_budget(estimate_volume(coarse.boundary_surface(), float(size)), max_elements,
                         f"sample {name} at --size {size:g}")
        else:
            check_budget(estimate_surface(coarse, float(size)), max_elements, f"sample {name} at --size {size:g}")
    mesh = sample_surface(name, staircase=staircase, staircase_smoothing=staircase_smoothing, **resolved)
    extra = {"sample": name, "parameters": resolved}
    if staircase:
        extra["staircase"] = {"voxel": staircase, "smoothing": staircase_smoothing}
    save(mesh, output, tags_array=tags_array, drop_tags=drop_tags, require=output_requirements(name),
         extra=extra)


def output_requirements(name: str) -> list[str]:
    """What ``cardiomesh sample NAME`` checks before it writes: the generator has
    checked everything already (self-intersections included); here the cheap
    checks again, less the defects the sample carries on purpose."""
    smp = SAMPLES[name]
    if smp.kind == "volume":
        from cardiomesh_cli.validate import VOLUME_OUTPUT_REQUIREMENTS

        return list(VOLUME_OUTPUT_REQUIREMENTS)
    reqs = ["manifold", "oriented", "no_degenerate", "tags"]
    if smp.closed:
        reqs.append("closed")
    reqs.append("outward")  # nesting-aware: the shell's inner sphere faces its centre
    return [r for r in reqs if r not in smp.defects]


command.__doc__ = inspect.cleandoc(command.__doc__ or "") + "\n\n" + _epilog()

plugin = Plugin(path="sample", summary="Write a sample geometry: idealised LV/BiV/atrium/heart surfaces, tet meshes, segmentation-like surfaces.",
                command=command, function=sample_surface, inputs=(), outputs=("output",))
