"""cardiomesh thickness: the surface-thickness algorithm (Section 2.3.2)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def check_walls(surface, internal, external, internal2=(), path=None, allow_open: bool = False):
    """The input conditions of the algorithm: both walls present, tags disjoint, a closed wall."""
    from cardiomesh_cli.errors import InputError, MeshError
    from cardiomesh_cli.options import require_tags_exist
    from cardiomesh_cli.validate import failures

    if not surface.has_tags:
        raise InputError("no tags: the thickness needs the internal and external walls as tags", path)
    if not internal or not external:
        raise InputError("give both --internal and --external tags", path)
    require_tags_exist(surface, internal, path, "internal tag")
    require_tags_exist(surface, external, path, "external tag")
    require_tags_exist(surface, internal2, path, "internal2 tag")
    groups = [("--internal", set(internal)), ("--internal2", set(internal2)), ("--external", set(external))]
    for i in range(3):
        for j in range(i + 1, 3):
            both = groups[i][1] & groups[j][1]
            if both:
                raise InputError(f"tag {sorted(both)[0]} is in both {groups[i][0]} and {groups[j][0]}", path)
    if not allow_open:
        probs = failures(surface, ["closed"])
        if probs:
            raise MeshError(f"{probs[0]}: the thickness needs both walls of a closed wall surface", path,
                            hint="close the base first, or pass --allow-open if the walls face each other anyway")


def surface_thickness(surface, internal, external, internal2=(), name: str = "thickness",
                      extend: str = "project", path=None, allow_open: bool = False):
    """A copy of ``surface`` with the thickness in point array ``name``."""
    from cardiomesh_cli.fields import surface_thickness as kernel

    check_walls(surface, list(internal), list(external), list(internal2), path, allow_open)
    res = kernel(surface.points, surface.triangles, surface.tags, list(internal), list(external),
                 list(internal2), extend)
    out = surface.copy()
    out.point_data[name] = res.thickness
    return out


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
    from cardiomesh_cli.options import load_surface, parse_int_list, save

    if extend not in ("project", "harmonic"):
        raise InputError(f"--extend {extend!r}: use project or harmonic")
    s = load_surface(input, tags_array, need_tags=True)
    out = surface_thickness(s, parse_int_list(internal, "--internal"), parse_int_list(external, "--external"),
                            parse_int_list(internal2, "--internal2"), name, extend, input, allow_open)
    t = out.point_data[name]
    info(f"{name}: min {t.min():.6g}, mean {t.mean():.6g}, max {t.max():.6g}")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="thickness", summary="Wall thickness of a tagged surface (eq. 10, or eq. 11 with a septum).",
                command=command, function=surface_thickness, requires={"input": ('surface', 'finite', 'no_degenerate')})
