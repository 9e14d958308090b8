"""cardiomesh check: the validation gate for Makefiles and pipelines."""

from __future__ import annotations

import json
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import InputFile, Json, TagsArray


def check_mesh(mesh, require: list[str] | None = None, skip: list[str] | None = None) -> list[str]:
    """Unmet requirements (empty when the mesh passes)."""
    from cardiomesh_cli.validate import DEFAULT_CHECK, failures

    reqs = [r for r in DEFAULT_CHECK if r not in (skip or [])] + list(require or [])
    return failures(mesh, reqs)


def command(
    input: InputFile,
    require: Annotated[Optional[str], typer.Option("--require", help="Extra requirements, comma-separated: closed, tags, tagged, conforming, no_islands (no component under 1% of the largest one's area) (the defaults are always checked).")] = None,
    skip: Annotated[Optional[str], typer.Option("--skip", help="Default requirements to skip, comma-separated (e.g. no_self_intersections).")] = None,
    json_output: Json = False,
    tags_array: TagsArray = None,
):
    """Exit 0 when the mesh meets the requirements, exit 2 with one line per unmet
    requirement otherwise.

    Default requirements: readable, non-empty, finite coordinates, indices in range,
    no degenerate or duplicate cells, no coincident vertices, manifold, consistently
    oriented, outward when closed, no self-intersections, no inverted elements.
    """
    from cardiomesh_cli.console import error, info, warn
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_mesh
    from cardiomesh_cli.validate import ALL_REQUIREMENTS, unit_hint

    req = [r.strip() for r in (require or "").split(",") if r.strip()]
    sk = [r.strip() for r in (skip or "").split(",") if r.strip()]
    unknown = [r for r in req + sk if r not in ALL_REQUIREMENTS]
    if unknown:
        which = "--require" if unknown[0] in req else "--skip"
        raise InputError(f"{which}: unknown requirement {', '.join(unknown)}", hint="valid: " + ", ".join(ALL_REQUIREMENTS))
    mesh = load_mesh(input, tags_array)
    problems = check_mesh(mesh, req, sk)
    hint = unit_hint(mesh)
    if json_output:
        print(json.dumps({"file": str(input), "ok": not problems, "problems": problems, "unit_hint": hint}, indent=2))
    else:
        if hint:
            warn(f"{input}: {hint}")
        for p in problems:
            error(f"{input}: {p}")
        if not problems:
            info(f"{input}: ok")
    if problems:
        raise typer.Exit(2)


plugin = Plugin(path="check", summary="Validate a mesh; exit 2 with one line per unmet requirement.",
                command=command, function=check_mesh, requires={"input": ("mesh",)}, outputs=())
