"""cardiomesh thickness: the surface-thickness algorithm (Section 2.3.2)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    internal: Annotated[str, typer.Option("--internal", help="Comma-separated tags of the internal wall T_INT1 (e.g. the (LV) endocardium).", show_default=False)],
    external: Annotated[str, typer.Option("--external", help="Comma-separated tags of the external wall T_EXT (the epicardium).", show_default=False)],
    internal2: Annotated[Optional[str], typer.Option("--internal2", help="Tags of the second internal wall T_INT2 (e.g. the RV endocardium) for biventricular/biatrial surfaces: eq. (11) with the septum.")] = None,
    name: Annotated[str, typer.Option("--name", help="Name of the point array to write (length units of the file, e.g. mm).")] = "thickness",
    extend: Annotated[str, typer.Option("--extend", help="How the other tags (e.g. the base) get a value: project = the value at the nearest point of the walls' border; harmonic = Laplace–Beltrami extension from the walls.")] = "project",
    allow_open: Annotated[bool, typer.Option("--allow-open", help="Accept a surface with boundary rings (by default the wall surface must be closed).")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Wall thickness at every point (Section 2.3.2).

    On the walls: τ = max(D_EXT, D_INT1) (eq. 10), or with --internal2
    τ = max(min(max(D_INT1, D_INT2), D_EXT), D_INT) (eq. 11), where D_X is the
    unsigned distance from wall X; then defined on the other tags by projection
    or harmonic extension.
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_surface, parse_int_list, reporting, save

    if extend not in ("project", "harmonic"):
        raise InputError(f"--extend {extend!r}: use project or harmonic")
    s = load_surface(input, tags_array, need_tags=True)
    with reporting(input):
        from cardiomesh_cli.algorithms.surface_thickness import surface_thickness
        out = surface_thickness(s, parse_int_list(internal, "--internal"), parse_int_list(external, "--external"),
                                parse_int_list(internal2, "--internal2"), name, extend, allow_open=allow_open)
    t = out.point_data[name]
    info(f"{name}: min {t.min():.6g}, mean {t.mean():.6g}, max {t.max():.6g}")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="thickness", summary="Wall thickness of a tagged surface (eq. 10, or eq. 11 with a septum).",
                command=command, function=lazy("surface_thickness"), requires={"input": ('surface', 'finite', 'no_degenerate')})
