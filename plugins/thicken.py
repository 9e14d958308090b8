"""cardiomesh thicken: the surface-thickening algorithm (Section 2.1.4)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    sigma: Annotated[float, typer.Option("--min", metavar="LENGTH", help="Minimum thickness σ to reach (length units of the file, e.g. mm); with --invert, the maximum.", show_default=False)],
    array: Annotated[str, typer.Option("--array", help="Point array with the thickness τ (e.g. from 'cardiomesh thickness'; length).")] = "thickness",
    alpha: Annotated[float, typer.Option("--alpha", help="Factor α of the warp w = ½ α (σ − τ) n (dimensionless; 2 with the other wall excluded moves one side by the whole gap).")] = 1.0,
    exclude_tags: Annotated[Optional[str], typer.Option("--exclude-tags", help="Comma-separated tags whose points do not move (e.g. the epicardium at an atrial septum).")] = None,
    invert: Annotated[bool, typer.Option("--invert", help="Make the wall thinner where τ > σ instead (eq. 3).")] = False,
    iterations: Annotated[int, typer.Option("--iterations", min=1, max=100, help="Passes (1 to 100): after each, the thickness is recomputed from the wall tags and the warp re-applied where it is still below σ (needs --internal/--external). 1 = the paper's single warp.")] = 1,
    internal: Annotated[Optional[str], typer.Option("--internal", help="Tags of the internal wall, to recompute the thickness after the warp (as in 'cardiomesh thickness').")] = None,
    external: Annotated[Optional[str], typer.Option("--external", help="Tags of the external wall, to recompute the thickness after the warp.")] = None,
    internal2: Annotated[Optional[str], typer.Option("--internal2", help="Tags of the second internal wall (biventricular/biatrial), to recompute the thickness.")] = None,
    tolerance: Annotated[float, typer.Option("--tolerance", help="Stop iterating when every moved point is within this fraction of σ from it (dimensionless).")] = 0.01,
    skip_self_intersections: Annotated[bool, typer.Option("--skip-self-intersections", help="Do not test the result for self-intersections, nor smooth the warp where the moved wall would cross itself (faster; the result may be invalid).")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Thicken a wall where it is thinner than σ (Section 2.1.4, eqs. 2–3): every
    point with τ < σ moves by w = ½ α (σ − τ) n along its outward normal, so both
    sides of a thin wall move apart.  The input must be closed and outward
    oriented (normals out of the wall material).  Where the warp would make the
    wall cross itself (noisy normals on a staircased or remeshed wall), its
    directions are smoothed there (lengths kept); a result that still crosses
    itself where the warp moved it is not written (the test covers the moved
    triangles against the whole surface; a crossing the input had elsewhere is
    the input's: 'cardiomesh check' reports it).

    With the wall tags the thickness is measured again after the warp and
    written to --array, and --iterations N re-applies the warp until the minimum
    is met (the single normal warp undershoots where the two sides are not
    parallel).
    """
    from cardiomesh_cli.console import info, warn
    from cardiomesh_cli.options import load_surface, parse_int_list, reporting, save, tune_process

    tune_process()  # nothing here multiplies matrices: one BLAS thread, freed memory kept
    s = load_surface(input, tags_array)
    with reporting(input, sigma="--min"):
        from cardiomesh_cli.algorithms.surface_thickening import thicken_surface
        out, res = thicken_surface(s, array, sigma, alpha, parse_int_list(exclude_tags, "--exclude-tags"), invert,
                                   iterations, parse_int_list(internal, "--internal"),
                                   parse_int_list(external, "--external"), parse_int_list(internal2, "--internal2"),
                                   tolerance, unfold=not skip_self_intersections)
    moved = int(res.moved.sum())
    if res.passes == 0:
        info(f"{input}: no point has {array} {'>' if invert else '<'} {sigma:g}; nothing moved")
    else:
        msg = f"moved {moved} points in {res.passes} pass(es)"
        if res.history:
            msg += f"; {'max' if invert else 'min'} thickness of the moved region now {res.history[-1]:.4g} (target {sigma:g})"
            off = (res.history[-1] - sigma) if invert else (sigma - res.history[-1])
            if off > tolerance * sigma:
                warn(f"target {sigma:g} not reached within {tolerance:g}·σ; try --iterations or a larger --alpha")
        info(msg)
    # the warp keeps the triangles, so the result is as closed, manifold and consistently
    # oriented as the checked input; what can change is the side the normals face (and
    # whether the moved walls cross): one validation pass (one edge table) checks both
    reqs = ["outward"]
    if not skip_self_intersections:
        reqs.append("no_self_intersections")
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs,
         hint="lower --min or --alpha")


plugin = Plugin(path="thicken", summary="Thicken (or thin) a wall where its thickness is below (above) σ.",
                command=command, function=lazy("thicken_surface"), requires={"input": ('surface', 'finite', 'no_degenerate')})
