"""cardiomesh connect surfaces: the surface-connection algorithm (paper §2.1.1)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, Output, TagsArray

INPUT = ("surface", "finite", "no_degenerate", "manifold", "oriented")


def command(
    surface1: Annotated[str, typer.Argument(help="First open surface (Σ1).", show_default=False)],
    surface2: Annotated[str, typer.Argument(help="Second open surface (Σ2).", show_default=False)],
    output: Output,
    ring1: Annotated[Optional[str], typer.Option("--ring1", help="Ring of SURFACE1 to connect: a label R1, R2, ... as 'cardiomesh info' / 'cardiomesh rings' print, near:X,Y,Z (the ring whose centroid is nearest, file units), tag:T, or auto (default: the pair of rings, one per surface, with the smallest mean distance).")] = None,
    ring2: Annotated[Optional[str], typer.Option("--ring2", help="Ring of SURFACE2 to connect (same forms as --ring1; auto pairs it with the chosen ring 1 by mean distance).")] = None,
    tag: Annotated[Optional[int], typer.Option("--tag", help="Tag of the connecting band's triangles (default: one more than the largest input tag).")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Join two open surfaces separated by a gap with a band of triangles between
    one boundary ring of each (surface-connection, Fedele & Quarteroni §2.1.1).

    The band starts at the ring-1 point nearest to ring 2 and its closest point
    on ring 2, always adds the triangle with the shorter connecting edge and
    closes with one last triangle: n1 + n2 triangles for rings of n1 and n2
    points.  Ring vertices are shared (no duplicate points), the band is
    oriented like both inputs (surface 2 is flipped, with a message, if its
    normals disagree with surface 1's across the gap).  Input tags are kept;
    untagged inputs get tag 1 (SURFACE1) and 2 (SURFACE2).  The result is
    checked (manifold, consistently oriented, no self-intersections, no
    degenerate triangles) before it is written; the self-intersection test
    covers what the connection can make cross: the band against both surfaces
    and the two surfaces against each other (a crossing inside one input is
    that input's: 'cardiomesh check' reports it).
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.options import load_surface, reporting, save, tune_process

    tune_process()  # no large matrices here: one BLAS thread (the ring fits), memory kept

    s1 = load_surface(surface1, tags_array)
    s2 = load_surface(surface2, tags_array)
    notes: list = []
    from cardiomesh_cli.algorithms.surface_connection import connect_surfaces
    with reporting(surface1, files={"s1": surface1, "s2": surface2}):
        out, r1, r2 = connect_surfaces(s1, s2, ring1, ring2, tag, notes)
    for n in notes:
        console.info(f"{surface2}: {n}")
    console.info(f"connected {surface1} ring {r1.label} ({r1.n_points} points) to {surface2} ring "
                 f"{r2.label} ({r2.n_points} points): {r1.n_points + r2.n_points} band triangles")
    save(out, output, inputs=[surface1, surface2], force=force, tags_array=tags_array)


plugin = Plugin(path="connect.surfaces", summary="Connect two open surfaces across a gap (surface-connection).",
                command=command, function=lazy("connect_surfaces"), requires={"surface1": INPUT, "surface2": INPUT},
                guarantees={"output": ("no_degenerate", "manifold", "oriented", "no_self_intersections")})
