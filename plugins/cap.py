"""cardiomesh cap: close boundary rings (in/outlets) with flat caps that reuse the
ring's vertices, so a mesh of the capped surface still conforms along the ring."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def cap_rings(surface, rings: list[str] | None = None, tag: int | None = None, path=None):
    """Close the chosen boundary rings (all when None) by a fan of triangles from
    the ring's centroid: the ring's own vertices and edges are reused, one point is
    added per cap, the caps are oriented with the surface.  Each cap gets ``tag``,
    or its own tag (one above the largest, in ring order) when None.
    Returns (surface, [(ring label, cap tag, triangles)])."""
    import numpy as np

    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.rings import extract_rings, select_ring

    all_rings = extract_rings(surface)
    if not all_rings:
        raise InputError("the surface is closed: no ring to cap", path)
    chosen = all_rings if not rings else [select_ring(all_rings, s, path, what="ring") for s in rings]
    labels = [r.label for r in chosen]
    if len(set(labels)) != len(labels):
        raise InputError("a ring is chosen twice", path, hint="rings: " + ", ".join(labels))
    tags = surface.with_tags_or(1)
    next_tag = int(tags.max()) + 1 if len(tags) else 1
    pts, tris, ctags, report = [surface.points], [surface.triangles], [tags], []
    n = surface.n_points
    for i, r in enumerate(chosen):
        v = np.asarray(r.vertices)
        c = n
        n += 1
        pts.append(r.points.mean(0)[None, :])
        # the ring runs along the triangles' orientation: the cap uses each edge reversed
        fan = np.stack([np.roll(v, -1), v, np.full(len(v), c)], axis=1)
        t = tag if tag is not None else next_tag + i
        tris.append(fan)
        ctags.append(np.full(len(fan), t, np.int32))
        report.append((r.label, int(t), len(fan)))
    P = np.vstack(pts)
    out = Surface(P, np.vstack(tris).astype(np.int64), np.concatenate(ctags).astype(np.int32))
    for k, a in surface.point_data.items():  # the centre takes the ring's mean value
        a = np.asarray(a)
        extra = [a[np.asarray(r.vertices)].mean(0, keepdims=True) for r in chosen]
        out.point_data[k] = np.concatenate([a] + [e.astype(a.dtype) for e in extra])
    return out, report


def command(
    input: InputFile,
    output: Output,
    rings: Annotated[Optional[str], typer.Option("--rings", metavar="SEL;SEL", help="Rings to cap, separated by ';': labels R1.. as 'cardiomesh rings' prints them, near:X,Y,Z (file units) or tag:T (default: every boundary ring).")] = None,
    tag: Annotated[Optional[int], typer.Option("--tag", help="Tag of every cap (default: each cap its own new tag, one above the largest).")] = None,
    require_closed: Annotated[bool, typer.Option("--require-closed", help="Refuse to write the result unless it is closed (every ring capped), e.g. to mesh it next.")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Close boundary rings (vessel in/outlets, valve orifices) with flat caps: a
    fan from the ring's centroid over the ring's own vertices, oriented with the
    surface, one tag per cap (e.g. an outflow boundary).  The ring is not
    changed, so meshes of the capped surface conform with whatever else shares
    the ring; remesh the cap tags ('remesh --tags') for regular triangles.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.options import load_surface, save

    s = load_surface(input, tags_array)
    sels = [x.strip() for x in rings.split(";") if x.strip()] if rings else None
    out, report = cap_rings(s, sels, tag, path=input)
    for label, t, k in report:
        console.info(f"capped {label}: {k} triangles, tag {t}")
    reqs = ["manifold", "oriented"] + (["closed"] if require_closed else [])
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs)


plugin = Plugin(path="cap", summary="Close boundary rings with flat caps that reuse the ring's vertices.",
                command=command, function=cap_rings,
                requires={"input": ('surface', 'finite', 'manifold', 'oriented')})
