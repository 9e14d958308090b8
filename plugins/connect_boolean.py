"""cardiomesh connect boolean: the boolean-connection algorithm (paper §2.1.2)."""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.options import Force, Output, TagsArray

INPUT = ("surface", "finite", "no_degenerate", "manifold", "oriented", "closed", "outward")


class Op(str, Enum):
    difference = "difference"
    union = "union"
    intersection = "intersection"


def connect_boolean(s1, s2, op: str = "difference", clip_distance: float = 1.0, size: float = 1.0,
                    clip_only: int | None = None, remesh_band_only: bool = False,
                    report: dict | None = None):
    """Boolean connection of two closed, outward-oriented surfaces."""
    from cardiomesh_cli.algorithms.boolean_connection import boolean_connection

    return boolean_connection(s1, s2, op, clip_distance, size, clip_only, remesh_band_only, report)


def command(
    surface1: Annotated[str, typer.Argument(help="Σ1: closed surface with outward normals (e.g. the epicardium).", show_default=False)],
    surface2: Annotated[str, typer.Argument(help="Σ2: closed surface with outward normals crossing Σ1 (e.g. the endocardium).", show_default=False)],
    output: Output,
    op: Annotated[Op, typer.Option("--op", help="difference: Σ1 outside Σ2 joined to Σ2 inside Σ1 (e.g. the LV wall from epi − endo); union: both outside parts; intersection: both inside parts.")] = Op.difference,
    clip_distance: Annotated[float, typer.Option("--clip-distance", metavar="LENGTH", help="ε: each kept part is cut back to distance ε from the intersection curves (file units), leaving a gap that the connecting band fills smoothly; 0 keeps the sharp intersection.")] = ...,
    size: Annotated[float, typer.Option("--size", metavar="LENGTH", help="h: edge length of the remeshing of the kept parts and of the connecting bands (file units).")] = ...,
    clip_only: Annotated[Optional[int], typer.Option("--clip-only", help="Cut back at ε only surface 1 or only surface 2 (the other keeps its sharp edge at the intersection, e.g. a cannula entering a vessel).")] = None,
    remesh_band_only: Annotated[bool, typer.Option("--remesh-band-only", help="Remesh the kept parts only within 3h of the intersection (the rest keeps its triangles).")] = False,
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Join two intersecting closed surfaces into one smooth closed surface
    (boolean-connection, Fedele & Quarteroni §2.1.2).

    Steps: signed distances both ways; exact cuts at the intersection (triangles
    split, not dropped); keep the parts --op asks for; cut them back to ε from
    the intersection curves; remesh at h; connect every ring with its nearest
    partner (surface connection; several intersection curves work); remesh the
    connecting bands at h.  Output tags: 1 the kept part of SURFACE1, 2 the kept
    part of SURFACE2, 3, 4, ... one per connecting band (e.g. the valve annulus);
    the input tags are kept in the cell array 'input_tag'.  Both inputs must be
    closed and outward-oriented, and they must cross (a coplanar contact is
    reported).  The result is checked (closed, manifold, outward, no
    self-intersections) before it is written.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.kernels import quality
    from cardiomesh_cli.algorithms.boolean_connection import check_parameters
    from cardiomesh_cli.options import load_surface, reporting, save

    with reporting():  # before reading the files
        check_parameters(clip_distance, size, clip_only)
    s1 = load_surface(surface1, tags_array)
    s2 = load_surface(surface2, tags_array)
    from cardiomesh_cli.budget import check_budget, estimate_surface

    check_budget(estimate_surface(s1, size) + estimate_surface(s2, size), max_elements,
                 f"remeshing both surfaces at --size {size:g}", surface1)
    report: dict = {}
    with console.step("boolean connection"), reporting(surface1, files={"s1": surface1, "s2": surface2}):
        out = connect_boolean(s1, s2, op.value, clip_distance, size, clip_only, remesh_band_only, report)
    for n in report.get("notes", []):
        console.info(f"{surface2}: {n}")
    for w in report.get("warnings", []):
        console.warn(w)
    q = quality.triangle_quality(out.points, out.triangles)
    pairs = ", ".join(f"{a}-{b}" for a, b, _ in report.get("ring_pairs", []))
    console.info(f"{op.value}: {len(report.get('ring_pairs', []))} connecting band(s) ({pairs}), "
                 f"{out.n_cells} triangles, minimum quality {float(q.min()):.3f}")
    save(out, output, inputs=[surface1, surface2], force=force, tags_array=tags_array)


plugin = Plugin(path="connect.boolean", summary="Join two intersecting closed surfaces smoothly (boolean-connection).",
                command=command, function=connect_boolean, group_help="Join surfaces or volume meshes (the paper's connection algorithms).",
                requires={"surface1": INPUT, "surface2": INPUT},
                guarantees={"output": ("closed", "manifold", "oriented", "outward", "no_degenerate", "no_self_intersections")})
