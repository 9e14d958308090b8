"""cardiomesh thicken: the surface-thickening algorithm (Section 2.1.4)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def thicken_surface(surface, array: str = "thickness", sigma: float = 1.0, alpha: float = 1.0,
                    exclude_tags=(), invert: bool = False, iterations: int = 1,
                    internal=(), external=(), internal2=(), tolerance: float = 0.01, path=None):
    """Warp ``surface`` by w = ½ α (σ − τ) n (eqs. 2–3); returns (surface, ThickeningResult).

    With wall tags (``internal``/``external``[/``internal2``]) the thickness is
    recomputed after the warp (and after each of ``iterations`` passes) and
    written back to ``array``; without them the array is updated to the value the
    paper's warp aims at, τ + α(σ − τ) on the moved points.
    """
    import numpy as np

    from cardiomesh_cli.errors import InputError, MeshError
    from cardiomesh_cli.fields import outward_check, surface_thickness, tag_points, thicken_points
    from cardiomesh_cli.options import require_point_array, require_tags_exist

    probs = outward_check(surface.points, surface.triangles)
    if probs:
        raise MeshError(f"{probs[0]}: thickening moves points along the outward normals, which need a closed, "
                        "consistently and outward oriented surface", path, hint="run 'cardiomesh repair' first")
    if not np.isfinite(sigma) or sigma <= 0:
        raise InputError(f"--min {sigma}: the thickness threshold must be a positive length", path)
    if not np.isfinite(alpha) or alpha <= 0:
        raise InputError(f"--alpha {alpha}: the factor must be positive", path)
    tau = require_point_array(surface, array, path)
    if (tau < 0).any():
        raise InputError(f"point array {array!r} has negative values: not a thickness", path)
    exclude_tags = list(exclude_tags)
    if exclude_tags:
        if not surface.has_tags:
            raise InputError("--exclude-tags given but the surface has no tags", path)
        require_tags_exist(surface, exclude_tags, path, "excluded tag")
    # a point touching an excluded triangle stays put, so the excluded region is untouched
    movable = ~tag_points(surface.n_points, surface.triangles, surface.tags, exclude_tags)
    recompute = None
    walls = bool(internal) and bool(external)
    if (internal or external or internal2) and not walls:
        raise InputError("give both --internal and --external to recompute the thickness", path)
    if walls:
        for what, ts in (("internal tag", internal), ("external tag", external), ("internal2 tag", internal2)):
            require_tags_exist(surface, list(ts), path, what)

        def recompute(P):
            return surface_thickness(P, surface.triangles, surface.tags, list(internal), list(external),
                                     list(internal2), "project").thickness
    elif iterations > 1:
        raise InputError(f"--iterations {iterations} needs the thickness recomputed after each pass",
                         path, hint="give the wall tags with --internal/--external (as for 'cardiomesh thickness')")
    res = thicken_points(surface.points, surface.triangles, tau, sigma, alpha, invert=invert,
                         movable=movable, iterations=iterations, recompute=recompute, tolerance=tolerance)
    out = surface.copy()
    out.points = res.points
    if walls:
        out.point_data[array] = recompute(res.points) if res.passes else tau
    else:
        sel = (tau > sigma) if invert else (tau < sigma)
        sel &= movable
        out.point_data[array] = np.where(sel, tau + alpha * (sigma - tau), tau)
    return out, res


def command(
    input: InputFile,
    output: Output,
    sigma: Annotated[float, typer.Option("--min", metavar="LENGTH", help="Minimum thickness σ to reach (length units of the file, e.g. mm); with --invert, the maximum.", show_default=False)],
    array: Annotated[str, typer.Option("--array", help="Point array with the thickness τ (e.g. from 'cardiomesh thickness'; length).")] = "thickness",
    alpha: Annotated[float, typer.Option("--alpha", help="Factor α of the warp w = ½ α (σ − τ) n (dimensionless; 2 with the other wall excluded moves one side by the whole gap).")] = 1.0,
    exclude_tags: Annotated[Optional[str], typer.Option("--exclude-tags", help="Comma-separated tags whose points do not move (e.g. the epicardium at an atrial septum).")] = None,
    invert: Annotated[bool, typer.Option("--invert", help="Make the wall thinner where τ > σ instead (eq. 3).")] = False,
    iterations: Annotated[int, typer.Option("--iterations", help="Passes: after each, the thickness is recomputed from the wall tags and the warp re-applied where it is still below σ (needs --internal/--external). 1 = the paper's single warp.")] = 1,
    internal: Annotated[Optional[str], typer.Option("--internal", help="Tags of the internal wall, to recompute the thickness after the warp (as in 'cardiomesh thickness').")] = None,
    external: Annotated[Optional[str], typer.Option("--external", help="Tags of the external wall, to recompute the thickness after the warp.")] = None,
    internal2: Annotated[Optional[str], typer.Option("--internal2", help="Tags of the second internal wall (biventricular/biatrial), to recompute the thickness.")] = None,
    tolerance: Annotated[float, typer.Option("--tolerance", help="Stop iterating when every moved point is within this fraction of σ from it (dimensionless).")] = 0.01,
    skip_self_intersections: Annotated[bool, typer.Option("--skip-self-intersections", help="Do not test the result for self-intersections (faster; the result may be invalid).")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Thicken a wall where it is thinner than σ (Section 2.1.4, eqs. 2–3): every
    point with τ < σ moves by w = ½ α (σ − τ) n along its outward normal, so both
    sides of a thin wall move apart.  The input must be closed and outward
    oriented (normals out of the wall material); a self-intersecting result is
    not written.

    With the wall tags the thickness is measured again after the warp and
    written to --array, and --iterations N re-applies the warp until the minimum
    is met (the single normal warp undershoots where the two sides are not
    parallel).
    """
    from cardiomesh_cli.console import info, warn
    from cardiomesh_cli.options import load_surface, parse_int_list, save

    s = load_surface(input, tags_array)
    out, res = thicken_surface(s, array, sigma, alpha, parse_int_list(exclude_tags, "--exclude-tags"), invert,
                               iterations, parse_int_list(internal, "--internal"),
                               parse_int_list(external, "--external"), parse_int_list(internal2, "--internal2"),
                               tolerance, input)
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
                command=command, function=thicken_surface, requires={"input": ('surface', 'finite', 'no_degenerate')})
