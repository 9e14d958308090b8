"""Capping: close boundary rings (vessel in/outlets, valve orifices) with flat caps
that reuse the ring's vertices, so a mesh of the capped surface still conforms
along the ring."""

from __future__ import annotations


def cap_rings(surface, rings: list[str] | None = None, tag: int | None = None):
    """Close the chosen boundary rings (all when None) by a fan of triangles from
    the ring's centroid: the ring's own vertices and edges are reused, one point is
    added per cap, the caps are oriented with the surface.  Each cap gets ``tag``,
    or its own tag (one above the largest, in ring order) when None.
    Returns (surface, [(ring label, cap tag, triangles)])."""
    import numpy as np

    from ..errors import InputError
    from ..mesh import Surface
    from ..kernels.rings import extract_rings, select_ring

    all_rings = extract_rings(surface)
    if not all_rings:
        raise InputError("the surface is closed: no ring to cap")
    chosen = all_rings if not rings else [select_ring(all_rings, s, None, what="rings") for s in rings]
    labels = [r.label for r in chosen]
    if len(set(labels)) != len(labels):
        raise InputError("a ring is chosen twice", hint="rings: " + ", ".join(labels))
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
