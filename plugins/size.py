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
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray

Name = Annotated[str, typer.Option("--name", help="Name of the point array that receives the mesh size h (length units of the file, e.g. mm).")]
Tags = Annotated[Optional[str], typer.Option("--tags", help="Comma-separated tags: compute h only on the points of these tags' triangles and keep the existing array --name elsewhere (it must exist).")]
SmoothName = Annotated[Optional[str], typer.Option("--smooth-name", help="Also write a smoothed copy ĥ of h under this point-array name (local averaging; stays within [min h, max h]).")]
SmoothIterations = Annotated[int, typer.Option("--smooth-iterations", min=0, max=1000, help="Number of averaging passes for --smooth-name (each pass mixes every value with its neighbours' mean; at most 1000).")]
SmoothRelaxation = Annotated[float, typer.Option("--smooth-relaxation", help="Weight λ in (0, 1] of the neighbours' mean in each averaging pass (dimensionless).")]


def _run(input, output, tags_array, force, fn, **kw):
    from cardiomesh_cli.console import info
    from cardiomesh_cli.options import load_surface, parse_int_list, reporting, save

    s = load_surface(input, tags_array)
    tags = parse_int_list(kw.pop("tags"), "--tags") or None
    with reporting(input, terms="--term"):
        out = fn(s, tags=tags, **kw)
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
    from cardiomesh_cli.algorithms.surface_mesh_size import size_constant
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
    from cardiomesh_cli.algorithms.surface_mesh_size import size_array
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
    from cardiomesh_cli.algorithms.surface_mesh_size import size_combine
    _run(input, output, tags_array, force, size_combine, terms=list(term), name=name, tags=tags,
         smooth_name=smooth_name, smooth_iterations=smooth_iterations, smooth_relaxation=smooth_relaxation)


constant_plugin = Plugin(path="size.constant", summary="Constant mesh size h = γ (surface-mesh-size).",
                         command=constant_command, function=lazy("size_constant"),
                         group_help="Build mesh-size fields on a surface (surface-mesh-size).",
                         requires={"input": ('surface', 'finite', 'no_degenerate')})
array_plugin = Plugin(path="size.array", summary="Mesh size from an array, eq. (12) (surface-mesh-size).",
                      command=array_command, function=lazy("size_array"), requires={"input": ('surface', 'finite', 'no_degenerate')})
combine_plugin = Plugin(path="size.combine", summary="Pointwise minimum of several array sizes, eq. (13).",
                        command=combine_command, function=lazy("size_combine"), requires={"input": ('surface', 'finite', 'no_degenerate')})
