"""cardiomesh cap: close boundary rings (in/outlets) with flat caps that reuse the
ring's vertices, so a mesh of the capped surface still conforms along the ring."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    rings: Annotated[Optional[str], typer.Option("--rings", metavar="SEL;SEL", help="Rings to cap, separated by ';': labels R1.. as 'cardiomesh rings' prints them, near:X,Y,Z (file units) or tag:T (default: every boundary ring).")] = None,
    tag: Annotated[Optional[int], typer.Option("--tag", help="Tag of every cap (default: each cap its own new tag, one above the largest).")] = None,
    fill: Annotated[str, typer.Option("--fill", help="How a ring is closed: fan = triangles from the ring's centroid to each ring edge (one point added); mesh = the ring's polygon meshed in its best-fit plane, edges up to the surface's median edge length, graded from the ring's own (regular triangles, points added; a ring that is not planar gets a smooth harmonic cap through it); auto = the fan unless it would fold (a jagged ring, as a segmentation's cut gives, is not star-shaped about its centroid), then the mesh.")] = "auto",
    require_closed: Annotated[bool, typer.Option("--require-closed", help="Refuse to write the result unless it is closed (every ring capped), e.g. to mesh it next.")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Close boundary rings (vessel in/outlets, valve orifices) with flat caps: a
    fan from the ring's centroid over the ring's own vertices (or, where that fan
    would fold over a jagged ring, the ring's polygon meshed in its plane: see
    --fill), oriented with the surface, one tag per cap (e.g. an outflow
    boundary).  The ring is not changed, so meshes of the capped surface conform
    with whatever else shares the ring; remesh the cap tags ('remesh --tags') for
    triangles of another size.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.options import load_surface, reporting, save

    s = load_surface(input, tags_array)
    sels = [x.strip() for x in rings.split(";") if x.strip()] if rings else None
    with reporting(input):
        from cardiomesh_cli.algorithms.capping import cap_rings
        out, report = cap_rings(s, sels, tag, fill)
    for label, t, k, how in report:
        if how == "fan, folded":
            console.warn(f"capped {label}: {k} triangles, tag {t}: its fan from the centroid folds and its polygon "
                         "could not be meshed in its plane (the ring crosses itself seen along its normal); "
                         "'cardiomesh check' will report the crossing")
            continue
        why = " (its fan from the centroid would fold)" if how in ("mesh", "ears") and fill == "auto" else ""
        console.info(f"capped {label}: {k} triangles, tag {t}, {how}{why}")
    reqs = ["manifold", "oriented"] + (["closed"] if require_closed else [])
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs)


plugin = Plugin(path="cap", summary="Close boundary rings with flat caps that reuse the ring's vertices.",
                command=command, function=lazy("cap_rings"),
                requires={"input": ('surface', 'finite', 'manifold', 'oriented')})
