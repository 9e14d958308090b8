"""cardiomesh rings: boundary rings, or the curves between two tags, as labelled polylines."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, TagsArray


def surface_rings(surface, between: list[tuple[int, int]] | None = None):
    """[(label, points (n,3), closed, tag_a, tag_b, length)] for the boundary rings
    (tag_a = the tag along the ring, tag_b = -1), or the curves between each pair."""
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.algorithms.surface_tagger import tag_border_curves

    out = []
    if not between:
        for r in extract_rings(surface):
            out.append((r.label, r.points, True, -1 if r.tag is None else r.tag, -1, r.perimeter))
        return out
    k = 0
    for t1, t2 in between:
        for c in tag_border_curves(surface, t1, t2):
            k += 1
            out.append((f"R{k}", c.points, c.closed, t1, t2, c.length))
    return out


def _parse_pair(text: str):
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import parse_int_list

    vals = parse_int_list(text, "--between")
    if len(vals) != 2 or vals[0] == vals[1]:
        raise InputError(f"--between {text!r}: give two different tags T1,T2")
    return vals[0], vals[1]


def command(
    input: InputFile,
    output: Annotated[Path, typer.Option("--output", "-o", help="Output polyline file (.vtp): one line cell per ring, cell arrays 'ring' (1, 2, ...), 'label' (R1, R2, ...), 'tag' (the tag along the ring, or T1), 'tag2' (T2 or -1), 'closed' (1/0) and 'length' (file units).")],
    between: Annotated[Optional[list[str]], typer.Option("--between", metavar="T1,T2", help="T1,T2: the curves along the edges shared by tag T1 and tag T2 triangles, oriented with T1 on the left, instead of the boundary rings. Repeat for several pairs.")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Extract the surface's boundary rings (open surfaces) or the curves between
    two tags (e.g. a valve annulus between endocardium and base), as labelled,
    ordered polylines.  Labels are stable: sorted by tag, then position.
    """
    import json

    import numpy as np

    from cardiomesh_cli import provenance
    from cardiomesh_cli.console import info
    from cardiomesh_cli.kernels.polylines import write_polylines
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import _same_file, load_surface, require_tags_exist, write_with_sidecar

    pairs = [_parse_pair(b) for b in (between or [])]
    s = load_surface(input, tags_array, need_tags=bool(pairs))
    require_tags_exist(s, sorted({t for p in pairs for t in p}), input)
    if _same_file(Path(input), Path(output)) and not force:
        raise InputError("output would overwrite an input", output, hint="choose another name or pass --force")
    rings = surface_rings(s, pairs)
    if not rings:
        raise InputError("no boundary rings: the surface is closed" if not pairs else "no curves between the tags", input,
                         hint=None if pairs else "use --between T1,T2 for the curves between two tags")
    rec = provenance.record([input], output=output)
    write_with_sidecar(output, lambda: [write_polylines(output, [r[1] for r in rings],
                    {"ring": np.arange(1, len(rings) + 1, dtype=np.int32), "label": [r[0] for r in rings],
                     "tag": np.array([r[3] for r in rings], np.int32), "tag2": np.array([r[4] for r in rings], np.int32),
                     "closed": np.array([int(r[2]) for r in rings], np.int32),
                     "length": np.array([r[5] for r in rings], np.float64)},
                    closed=[r[2] for r in rings], provenance=json.dumps(rec, sort_keys=True))], rec)
    for label, pts, closed, ta, tb, length in rings:
        c = np.round(pts.mean(0), 3).tolist()
        what = f"tags {ta}|{tb}" if tb != -1 else (f"tag {ta}" if ta != -1 else "untagged")
        info(f"{label}: {len(pts)} points, {'closed' if closed else 'open'}, length {length:.4g}, centroid {c}, {what}")
    info(f"wrote {output}")


plugin = Plugin(path="rings", summary="Boundary rings or the curves between two tags, as labelled polylines (VTP).",
                command=command, function=surface_rings,
                requires={"input": ('surface', 'finite', 'manifold')})
