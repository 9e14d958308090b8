"""cardiomesh extend: the harmonic-extension algorithm (Section 2.3.1)."""

from __future__ import annotations

from typing import Annotated, List, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def parse_ring_list(text: str | None) -> list[str]:
    """'R1,R3' or 'near:1,2,3;tag:5' -> selectors (``near:X,Y,Z`` keeps its commas)."""
    if not text:
        return []
    if ";" in text:
        return [p.strip() for p in text.split(";") if p.strip()]
    toks = [t.strip() for t in text.split(",")]
    out, i = [], 0
    while i < len(toks):
        t = toks[i]
        if t.lower().startswith("near:"):
            out.append(",".join(toks[i:i + 3]))
            i += 3
        else:
            if t:
                out.append(t)
            i += 1
    return out


def parse_ring_value(text: str) -> tuple[str, list[float]]:
    """'SEL=V' or 'SEL=V1,V2,V3' (a vector value)."""
    from cardiomesh_cli.errors import InputError

    sel, eq, val = str(text).rpartition("=")
    if not eq or not sel.strip():
        raise InputError(f"--ring-value {text!r}: expected SELECTOR=VALUE (e.g. R2=0.5 or near:0,0,10=1,0,0)")
    try:
        vals = [float(v) for v in val.split(",")]
    except ValueError:
        raise InputError(f"--ring-value {text!r}: {val!r} is not a number or a comma-separated vector") from None
    import math

    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"--ring-value {text!r}: non-finite value")
    return sel.strip(), vals


def command(
    input: InputFile,
    output: Output,
    arrays: Annotated[str, typer.Option("--arrays", help="Comma-separated point arrays to extend (scalars or vectors, e.g. a displacement in mm or a fibre field).", show_default=False)],
    from_tags: Annotated[str, typer.Option("--from-tags", help="Comma-separated tags T where the arrays are known (their values there are kept).", show_default=False)],
    zero_tags: Annotated[Optional[str], typer.Option("--zero-tags", help="Comma-separated tags T_* set to 0 (and Dirichlet 0 on their border).")] = None,
    ring_value: Annotated[Optional[List[str]], typer.Option("--ring-value", help="Dirichlet constant on a boundary ring, repeatable: SELECTOR=V (V a number, or V1,V2,V3 for a vector array). Selectors: a label R1.., near:X,Y,Z (file units), tag:T.")] = None,
    dirichlet_rings: Annotated[Optional[str], typer.Option("--dirichlet-rings", help="Boundary rings held at 0 (selectors separated by commas, or by ';' with near:X,Y,Z in file units). Other rings get the homogeneous Neumann condition.")] = None,
    plain_cotan: Annotated[bool, typer.Option("--plain-cotan", help="Use the plain cotangent Laplacian instead of the robust (intrinsic) one; only for good-quality meshes.")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Extend point arrays known on some tags to the rest of the surface by a
    Laplace–Beltrami solve (Section 2.3.1, eqs. 8–9): Dirichlet on the known
    region's border, 0 on --zero-tags, constants on chosen rings, homogeneous
    Neumann on the other rings.  Every imposed value is kept exactly; a part of
    the surface that touches no condition is an error.
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.options import load_surface, parse_int_list, reporting, save

    s = load_surface(input, tags_array, need_tags=True)
    rv = {}
    for text in ring_value or []:
        sel, v = parse_ring_value(text)
        rv[sel] = v
    names = [a.strip() for a in arrays.split(",") if a.strip()]
    with reporting(input, ring_values="--ring-value"):
        from cardiomesh_cli.algorithms.harmonic_extension import extend_arrays
        out, res = extend_arrays(s, names, parse_int_list(from_tags, "--from-tags"),
                                 parse_int_list(zero_tags, "--zero-tags"), rv, parse_ring_list(dirichlet_rings),
                                 robust=not plain_cotan)
    rings = ", ".join(f"{k}={v['value']}" for k, v in res.info["rings"].items()) or "none"
    info(f"extended {', '.join(names)} to {res.info['solved_points']} points "
         f"({res.info['known_points']} known, {res.info['zero_points']} zero; Dirichlet rings: {rings})")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="extend", summary="Extend point arrays from some tags to the whole surface (harmonic-extension).",
                command=command, function=lazy("extend_arrays"),
                requires={"input": ('surface', 'finite', 'no_degenerate', 'manifold')})
