"""cardiomesh extend: the harmonic-extension algorithm (Section 2.3.1)."""

from __future__ import annotations

from typing import Annotated, List, Optional

import typer

from cardiomesh_cli import Plugin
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


def _array_values(surface, name: str, known, path):
    from cardiomesh_cli.options import require_point_array

    return require_point_array(surface, name, path, components=None, finite_on=known)


def extend_arrays(surface, arrays, from_tags, zero_tags=(), ring_values=None, dirichlet_rings=(),
                  robust: bool = True, path=None):
    """A copy of ``surface`` with each array in ``arrays`` harmonically extended from ``from_tags``.

    ``ring_values``: {selector: value (float or list)}; ``dirichlet_rings``: selectors
    of rings held at 0.  Returns (surface, ExtensionResult).
    """
    import numpy as np

    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.fields import RingCondition, harmonic_extend, tag_points
    from cardiomesh_cli.options import require_tags_exist
    from cardiomesh_cli.rings import extract_rings, select_ring

    arrays = list(arrays)
    if not arrays:
        raise InputError("give the arrays to extend with --arrays A,B", path)
    if not surface.has_tags:
        raise InputError("no tags: the known region is given by tags", path)
    if not from_tags:
        raise InputError("give the tags where the arrays are known with --from-tags", path)
    require_tags_exist(surface, from_tags, path, "known tag")
    require_tags_exist(surface, zero_tags, path, "zero tag")
    known = tag_points(surface.n_points, surface.triangles, surface.tags, from_tags)
    blocks = [_array_values(surface, a, known, path) for a in arrays]
    widths = [b.shape[1] for b in blocks]
    values = np.hstack(blocks)
    values = np.where(np.isfinite(values), values, 0.0)
    rings = []
    selectors = [(s, None) for s in dirichlet_rings] + list((ring_values or {}).items())
    if selectors:
        all_rings = extract_rings(surface)
        used: dict[str, str] = {}
        for sel, val in selectors:
            ring = select_ring(all_rings, sel, path, "ring")
            if ring.label in used:
                raise InputError(f"ring {ring.label} is selected twice ({used[ring.label]!r} and {sel!r})", path)
            used[ring.label] = sel
            full = None
            if val is not None:
                v = np.atleast_1d(np.asarray(val, np.float64))
                parts = []
                for name, w in zip(arrays, widths):
                    if v.size == 1:
                        parts.append(np.full(w, v[0]))
                    elif v.size == w:
                        parts.append(v)
                    else:
                        raise InputError(f"--ring-value {sel}: {v.size} components for array {name!r} with {w}", path)
                full = np.concatenate(parts)
            rings.append(RingCondition(ring.label, ring.vertices, full))
    try:
        res = harmonic_extend(surface.points, surface.triangles, surface.tags, values, list(from_tags),
                              list(zero_tags), rings, robust=robust)
    except InputError as e:
        raise type(e)(e.message, path, e.hint) from None
    out = surface.copy()
    col = 0
    for name, w, orig in zip(arrays, widths, blocks):
        v = res.values[:, col:col + w]
        col += w
        shape = np.asarray(surface.point_data[name]).shape
        out.point_data[name] = v.reshape(shape) if len(shape) > 1 else v[:, 0]
    return out, res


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
    from cardiomesh_cli.options import load_surface, parse_int_list, save

    s = load_surface(input, tags_array, need_tags=True)
    rv = {}
    for text in ring_value or []:
        sel, v = parse_ring_value(text)
        rv[sel] = v
    names = [a.strip() for a in arrays.split(",") if a.strip()]
    out, res = extend_arrays(s, names, parse_int_list(from_tags, "--from-tags"),
                             parse_int_list(zero_tags, "--zero-tags"), rv, parse_ring_list(dirichlet_rings),
                             robust=not plain_cotan, path=input)
    rings = ", ".join(f"{k}={v['value']}" for k, v in res.info["rings"].items()) or "none"
    info(f"extended {', '.join(names)} to {res.info['solved_points']} points "
         f"({res.info['known_points']} known, {res.info['zero_points']} zero; Dirichlet rings: {rings})")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="extend", summary="Extend point arrays from some tags to the whole surface (harmonic-extension).",
                command=command, function=extend_arrays,
                requires={"input": ('surface', 'finite', 'no_degenerate', 'manifold')})
