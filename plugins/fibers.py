"""cardiomesh fibers: rule-based myocardial fibres (LDRB, Bayer et al. 2012) on a
tagged tetrahedral LV or bi-ventricular mesh."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

CARP_EXTS = (".pts", ".elem")


Angle = "DEGREES"


def command(
    input: InputFile,
    output: Output,
    base: Annotated[str, typer.Option("--base", help="Face tag(s) of the base (comma-separated numbers or names): ψ = 1 there.", show_default=False)],
    endo: Annotated[str, typer.Option("--endo", help="Face tag(s) of the (LV) endocardium, e.g. 6 or 3,13.", show_default=False)],
    epi: Annotated[str, typer.Option("--epi", help="Face tag(s) of the epicardium.", show_default=False)],
    rv_endo: Annotated[Optional[str], typer.Option("--rv-endo", help="Face tag(s) of the RV endocardium: a bi-ventricular mesh (septal rules of the paper).")] = None,
    alpha_endo: Annotated[float, typer.Option("--alpha-endo", metavar=Angle, help="Helix angle of the fibres on the endocardium, in degrees (against the circumferential direction, positive towards the base).")] = 60.0,
    alpha_epi: Annotated[float, typer.Option("--alpha-epi", metavar=Angle, help="Helix angle of the fibres on the epicardium, in degrees.")] = -60.0,
    beta_endo: Annotated[float, typer.Option("--beta-endo", metavar=Angle, help="Sheet angle on the endocardium, in degrees (rotation of the sheet about the fibre).")] = -65.0,
    beta_epi: Annotated[float, typer.Option("--beta-epi", metavar=Angle, help="Sheet angle on the epicardium, in degrees.")] = 25.0,
    space: Annotated[str, typer.Option("--space", help="Where the directions live: point (one per vertex, P1 like fenicsx-ldrb's default) or cell (one per tetrahedron). An openCARP output (.pts/.elem) always gets per-element fibres in its .lon as well.")] = "point",
    save_fields: Annotated[bool, typer.Option("--save-fields", help="Also write the Laplace fields as point arrays (ldrb_apex_base, ldrb_epi, ldrb_lv, and ldrb_rv, ldrb_lv_rv for a bi-ventricular mesh; dimensionless, 0..1) for checking.")] = False,
    apex: Annotated[Optional[str], typer.Option("--apex", metavar="X,Y,Z", help="Apex point in file units (the nearest vertex is used); default: the vertex farthest from the base (max of −Δu = 1, u = 1 on the base).")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Myocardial fibres by the Laplace–Dirichlet rule-based algorithm (Bayer et al. 2012).

    Solves Laplace problems on the tetrahedra (apex→base; endocardia→epicardium; LV→RV
    for a bi-ventricular mesh), then rotates the local frame by the helix angle α and
    the sheet angle β, interpolating frames with quaternions (bislerp).  Writes unit,
    mutually orthogonal arrays ``fiber``, ``sheet`` and ``normal`` (sheet-normal).
    Tags are the boundary-face tags of the mesh (numbers, or names known from the file
    or --tag-names).
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_mesh, parse_int_list, parse_point, reporting, save

    if space not in ("point", "cell"):
        raise InputError(f"--space {space!r}: use point or cell")
    mesh = load_mesh(input, tags_array)
    tags = {opt: parse_int_list(val, opt) for opt, val in
            (("--base", base), ("--endo", endo), ("--epi", epi), ("--rv-endo", rv_endo))}
    apex_point = parse_point(apex, "--apex") if apex else None
    carp = Path(output).suffix.lower() in CARP_EXTS
    from cardiomesh_cli.algorithms.fibers import compute_fibers

    with reporting(input):
        out = compute_fibers(mesh, tags["--base"], tags["--endo"], tags["--epi"], tags["--rv-endo"],
                             alpha_endo=alpha_endo, alpha_epi=alpha_epi, beta_endo=beta_endo, beta_epi=beta_epi,
                             space=space, save_fields=save_fields, apex=apex_point, also_cells=carp, path=input)
    kind = "bi-ventricular" if tags["--rv-endo"] else "LV"
    n = out.n_points if space == "point" else out.n_cells
    info(f"fibres ({kind}, {space}s): {n} directions; α {alpha_endo:g}° → {alpha_epi:g}°, β {beta_endo:g}° → {beta_epi:g}°")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="fibers", summary="Rule-based myocardial fibres (LDRB) on a tagged LV or bi-ventricular tet mesh.",
                command=command, function=lazy("compute_fibers"))
