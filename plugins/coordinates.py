"""cardiomesh coordinates: universal ventricular coordinates (after Bayer et al. 2018)
of a tagged tetrahedral LV or bi-ventricular mesh, as point arrays."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    base: Annotated[str, typer.Option("--base", help="Face tag(s) of the base (numbers or names): uvc_z = 1 there.", show_default=False)],
    endo: Annotated[str, typer.Option("--endo", help="Face tag(s) of the (LV) endocardium: uvc_rho = 0 there.", show_default=False)],
    epi: Annotated[str, typer.Option("--epi", help="Face tag(s) of the epicardium: uvc_rho = 1 there.", show_default=False)],
    rv_endo: Annotated[Optional[str], typer.Option("--rv-endo", help="Face tag(s) of the RV endocardium: a bi-ventricular mesh (adds uvc_v, −1 LV and septum, +1 RV).")] = None,
    apex: Annotated[Optional[str], typer.Option("--apex", metavar="X,Y,Z", help="Apex point in file units (nearest vertex); default: the vertex farthest from the base.")] = None,
    reference: Annotated[Optional[str], typer.Option("--reference", metavar="DX,DY,DZ", help="Direction (unitless; projected off the long axis) where uvc_phi = 0; default: towards the RV for a bi-ventricular mesh, else the coordinate axis least aligned with the long axis.")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Universal ventricular coordinates as point arrays: uvc_z apico-basal (0 apex,
    1 base; dimensionless), uvc_rho transmural (0 endo, 1 epi; dimensionless), uvc_phi
    rotational (radians, −π..π about the long axis) and, bi-ventricular, uvc_v
    transventricular (−1 LV with the septum, +1 RV)."""
    from cardiomesh_cli.console import info
    from cardiomesh_cli.options import load_mesh, parse_int_list, parse_point, reporting, save

    mesh = load_mesh(input, tags_array)
    tags = {opt: parse_int_list(val, opt) for opt, val in
            (("--base", base), ("--endo", endo), ("--epi", epi), ("--rv-endo", rv_endo))}
    from cardiomesh_cli.algorithms.coordinates import compute_coordinates

    apex_point = parse_point(apex, "--apex") if apex else None
    ref_point = parse_point(reference, "--reference") if reference else None
    with reporting(input):
        out = compute_coordinates(mesh, tags["--base"], tags["--endo"], tags["--epi"], tags["--rv-endo"],
                                  apex=apex_point, reference=ref_point, path=input)
    info("coordinates: " + ", ".join(k for k in out.point_data if k.startswith("uvc_")))
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="coordinates", summary="Universal ventricular coordinates (apico-basal, transmural, rotational, transventricular).",
                command=command, function=lazy("compute_coordinates"))
