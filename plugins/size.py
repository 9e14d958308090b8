"""cardiomesh size constant|array|combine: the surface-mesh-size tool (Section 2.3.3).

* ``constant``: h = γ (eq. 12 with f ignored);
* ``array``: h = max{m, min{α f^β + γ, M}} (eq. 12), paper defaults α=1, β=1, γ=0, m=0, M=+∞;
* ``combine``: one eq.-(12) term per array, h = min_i h_i (eq. 13).

``--tags`` limits a run to the points of some tags' triangles, keeping an existing
``h`` elsewhere, so per-tag fields are built by running the tool several times.
``--smooth-name`` adds a smoothed copy ĥ (local averaging) that stays within
[min h, max h].
"""

from __future__ import annotations

from typing import Annotated, List, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

Name = Annotated[str, typer.Option("--name", help="Name of the point array that receives the mesh size h (length units of the file, e.g. mm).")]
Tags = Annotated[Optional[str], typer.Option("--tags", help="Comma-separated tags: compute h only on the points of these tags' triangles and keep the existing array --name elsewhere (it must exist).")]
SmoothName = Annotated[Optional[str], typer.Option("--smooth-name", help="Also write a smoothed copy ĥ of h under this point-array name (local averaging; stays within [min h, max h]).")]
SmoothIterations = Annotated[int, typer.Option("--smooth-iterations", help="Number of averaging passes for --smooth-name (each pass mixes every value with its neighbours' mean).")]
SmoothRelaxation = Annotated[float, typer.Option("--smooth-relaxation", help="Weight λ in (0, 1] of the neighbours' mean in each averaging pass (dimensionless).")]


def _apply(surface, name: str, values, tags, smooth_name, smooth_iterations, smooth_relaxation, path=None):
    """Write ``values`` (already restricted to ``mask`` when tags are given) into the surface."""
    import numpy as np

    from cardiomesh_cli.fields import smooth_point_field

    out = surface.copy()
    h, mask = values
    if mask is not None:
        old = np.asarray(out.point_data[name], np.float64).reshape(out.n_points, -1)[:, 0]
        h = np.where(mask, h, old)
    if not np.all(np.isfinite(h)) or (h <= 0).any():
        from cardiomesh_cli.errors import InputError

        bad = np.flatnonzero(~np.isfinite(h) | (h <= 0))
        raise InputError(f"mesh size {name!r} would be non-positive or non-finite at {bad.size} points "
                         f"(e.g. point {int(bad[0])})", path,
                         hint="the existing values outside --tags are invalid" if mask is not None else None)
    out.point_data[name] = h
    if smooth_name:
        out.point_data[smooth_name] = smooth_point_field(out.n_points, out.triangles, h,
                                                         smooth_iterations, smooth_relaxation)
    return out


def _selection(surface, name: str, tags: list[int] | None, path=None):
    """The point mask the run acts on (None: everywhere)."""
    import numpy as np

    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.fields import tag_points
    from cardiomesh_cli.options import require_point_array, require_tags_exist

    if not tags:
        return None
    if not surface.has_tags:
        raise InputError("--tags given but the surface has no tags", path)
    require_tags_exist(surface, tags, path)
    if name not in surface.point_data:
        raise InputError(f"--tags needs an existing point array {name!r} to keep outside the tags", path,
                         hint="run once without --tags first (e.g. size constant) to initialise it")
    old = require_point_array(surface, name, path)
    if (old <= 0).any():
        raise InputError(f"the existing array {name!r} has non-positive values", path)
    return tag_points(surface.n_points, surface.triangles, surface.tags, tags)


def _field(surface, array: str, mask, path=None):
    import numpy as np

    from cardiomesh_cli.options import require_point_array

    f = require_point_array(surface, array, path)
    return f if mask is None else np.where(mask, f, f[mask].mean() if mask.any() else 1.0)


def size_constant(surface, value: float, name: str = "h", tags: list[int] | None = None,
                  smooth_name: str | None = None, smooth_iterations: int = 10,
                  smooth_relaxation: float = 0.5, path=None):
    """h = γ on the selected points."""
    import numpy as np

    from cardiomesh_cli.errors import InputError

    if not np.isfinite(value) or value <= 0:
        raise InputError(f"--value {value}: a mesh size must be a positive length")
    mask = _selection(surface, name, tags, path)
    h = np.full(surface.n_points, float(value))
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation, path)


def size_array(surface, array: str, alpha: float = 1.0, beta: float = 1.0, gamma: float = 0.0,
               min: float = 0.0, max: float = float("inf"), name: str = "h", tags: list[int] | None = None,
               smooth_name: str | None = None, smooth_iterations: int = 10,
               smooth_relaxation: float = 0.5, path=None):
    """Eq. (12) on one array."""
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.fields import SizeTerm, size_from_array

    term = SizeTerm(array, alpha, beta, gamma, min, max)
    mask = _selection(surface, name, tags, path)
    f = _field(surface, array, mask, path)
    try:
        h = size_from_array(f, term)
    except InputError as e:
        raise InputError(e.message, path, e.hint) from None
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation, path)


def size_combine(surface, terms, name: str = "h", tags: list[int] | None = None,
                 smooth_name: str | None = None, smooth_iterations: int = 10,
                 smooth_relaxation: float = 0.5, path=None):
    """Eq. (13): pointwise minimum of eq.-(12) terms; ``terms`` are SizeTerm or "F:alpha=…" strings."""
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.fields import parse_size_term
    from cardiomesh_cli.fields import size_combine as combine

    try:
        terms = [parse_size_term(t) if isinstance(t, str) else t for t in terms]
    except InputError as e:
        raise InputError(e.message, path, e.hint) from None
    if not terms:
        raise InputError("give at least one --term ARRAY:alpha=…,beta=…", path)
    mask = _selection(surface, name, tags, path)
    fields = [_field(surface, t.array, mask, path) for t in terms]
    try:
        h, _which = combine(fields, terms)
    except InputError as e:
        raise InputError(e.message, path, e.hint) from None
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation, path)


def _run(input, output, tags_array, force, fn, **kw):
    from cardiomesh_cli.console import info
    from cardiomesh_cli.options import load_surface, parse_int_list, save

    s = load_surface(input, tags_array)
    tags = parse_int_list(kw.pop("tags"), "--tags") or None
    out = fn(s, tags=tags, path=input, **kw)
    h = out.point_data[kw["name"]]
    info(f"{kw['name']}: min {h.min():.6g}, max {h.max():.6g}, mean {h.mean():.6g}"
         + (f" (changed on {len(tags)} tag(s))" if tags else ""))
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


def constant_command(
    input: InputFile,
    output: Output,
    value: Annotated[float, typer.Option("--value", metavar="LENGTH", help="The constant mesh size γ (length units of the file, e.g. mm); must be positive.", show_default=False)],
    name: Name = "h",
    tags: Tags = None,
    smooth_name: SmoothName = None,
    smooth_iterations: SmoothIterations = 10,
    smooth_relaxation: SmoothRelaxation = 0.5,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Constant mesh size: h = γ (Section 2.3.3, algorithm 1)."""
    _run(input, output, tags_array, force, size_constant, value=value, name=name, tags=tags,
         smooth_name=smooth_name, smooth_iterations=smooth_iterations, smooth_relaxation=smooth_relaxation)


def array_command(
    input: InputFile,
    output: Output,
    array: Annotated[str, typer.Option("--array", help="Point array f the size is computed from (e.g. thickness in mm, or |mean curvature| in 1/mm).", show_default=False)],
    alpha: Annotated[float, typer.Option("--alpha", help="Factor α in h = max{m, min{α f^β + γ, M}} (units so that h is a length).")] = 1.0,
    beta: Annotated[float, typer.Option("--beta", help="Exponent β (dimensionless); a fractional β needs f >= 0, a negative one f != 0 or a finite --max.")] = 1.0,
    gamma: Annotated[float, typer.Option("--gamma", help="Offset γ added after the power (a length: file units, e.g. mm).")] = 0.0,
    min_: Annotated[float, typer.Option("--min", help="Lower bound m of h (file units, e.g. mm; >= 0).")] = 0.0,
    max_: Annotated[float, typer.Option("--max", help="Upper bound M of h (file units, e.g. mm; default +inf).")] = float("inf"),
    name: Name = "h",
    tags: Tags = None,
    smooth_name: SmoothName = None,
    smooth_iterations: SmoothIterations = 10,
    smooth_relaxation: SmoothRelaxation = 0.5,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Mesh size from one array: h = max{m, min{α f^β + γ, M}} (Section 2.3.3, eq. 12).

    Every resulting size must be positive and finite, else the command stops
    (exit 2) naming a point where it is not.
    """
    _run(input, output, tags_array, force, size_array, array=array, alpha=alpha, beta=beta, gamma=gamma,
         min=min_, max=max_, name=name, tags=tags, smooth_name=smooth_name,
         smooth_iterations=smooth_iterations, smooth_relaxation=smooth_relaxation)


def combine_command(
    input: InputFile,
    output: Output,
    term: Annotated[List[str], typer.Option("--term", help='One term per array, repeatable: "ARRAY:alpha=A,beta=B,gamma=G,min=m,max=M" (omitted keys take the paper defaults 1, 1, 0, 0, +inf; min/max/gamma are lengths).', show_default=False)],
    name: Name = "h",
    tags: Tags = None,
    smooth_name: SmoothName = None,
    smooth_iterations: SmoothIterations = 10,
    smooth_relaxation: SmoothRelaxation = 0.5,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Combine several arrays: h = min_i max{m_i, min{α_i f_i^β_i + γ_i, M_i}}
    (Section 2.3.3, eqs. 12–13).

    Example (the paper's Fig. 10): --term "curv:alpha=0.3,beta=-0.5,min=0.3,max=2"
    --term "thickness:alpha=0.5,min=0.3,max=2".
    """
    _run(input, output, tags_array, force, size_combine, terms=list(term), name=name, tags=tags,
         smooth_name=smooth_name, smooth_iterations=smooth_iterations, smooth_relaxation=smooth_relaxation)


constant_plugin = Plugin(path="size.constant", summary="Constant mesh size h = γ (surface-mesh-size).",
                         command=constant_command, function=size_constant,
                         group_help="Build mesh-size fields on a surface (surface-mesh-size).",
                         requires={"input": ('surface', 'finite', 'no_degenerate')})
array_plugin = Plugin(path="size.array", summary="Mesh size from an array, eq. (12) (surface-mesh-size).",
                      command=array_command, function=size_array, requires={"input": ('surface', 'finite', 'no_degenerate')})
combine_plugin = Plugin(path="size.combine", summary="Pointwise minimum of several array sizes, eq. (13).",
                        command=combine_command, function=size_combine, requires={"input": ('surface', 'finite', 'no_degenerate')})
