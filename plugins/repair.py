"""cardiomesh repair: fix what can be fixed safely and say what changed."""

from __future__ import annotations

from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def _split_collinear(s, bad: "np.ndarray", changes: list[str]):
    """Remove zero-area triangles with three distinct vertices by splitting the
    neighbour across their longest edge at the middle vertex (keeps the surface closed)."""
    import numpy as np

    tris = s.triangles
    tags = s.tags
    cell_data = s.cell_data
    he = tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = s.n_points
    key = he[:, 0] * n + he[:, 1]
    order = np.argsort(key)
    skey = key[order]
    remove = set()
    new_tris, new_src = [], []
    handled = 0
    for t in bad:  # loop over the defective triangles only
        a, b, c = tris[t]
        p = s.points[[a, b, c]]
        lens = [np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[1]), np.linalg.norm(p[0] - p[2])]
        k = int(np.argmax(lens))
        u, v, w = [(a, b, c), (b, c, a), (c, a, b)][k]  # u->v longest, w the middle vertex
        q = v * n + u
        i = np.searchsorted(skey, q)
        if i >= len(skey) or skey[i] != q:
            continue
        nb = int(order[i] // 3)
        if nb in remove or nb == t:
            continue
        x = [int(z) for z in tris[nb] if z not in (u, v)]
        if len(x) != 1:
            continue
        d = x[0]
        remove.update((int(t), nb))
        # neighbour (v, u, d) -> (v, w, d) and (w, u, d)
        new_tris += [(v, w, d), (w, u, d)]
        new_src += [nb, nb]
        handled += 1
    if not handled:
        return s
    keep = np.ones(len(tris), bool)
    keep[list(remove)] = False
    src = np.concatenate([np.flatnonzero(keep), np.array(new_src, np.int64)])
    s.triangles = np.vstack([tris[keep], np.array(new_tris, np.int64).reshape(-1, 3)])
    if tags is not None:
        s.tags = tags[src]
    s.cell_data = {k2: v2[src] for k2, v2 in cell_data.items()}
    changes.append(f"removed {handled} collinear zero-area triangles by splitting their neighbours")
    return s


def repair_surface(s, changes: list[str]):
    import numpy as np

    from cardiomesh_cli import topology
    from cardiomesh_cli.validate import coincident_vertex_groups, degenerate_triangles, duplicate_cells

    s = s.copy()
    labels = coincident_vertex_groups(s.points)
    uniq, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    if len(uniq) < s.n_points:
        changes.append(f"merged {s.n_points - len(uniq)} coincident vertices")
        s.triangles = inv[s.triangles]
        s.point_data = {k: v[first] for k, v in s.point_data.items()}
        s.points = s.points[first]
    tris = s.triangles
    rep = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
    if rep.any():
        changes.append(f"removed {int(rep.sum())} triangles with a repeated vertex")
        s = s.select_cells(~rep, compact=False)
    dup = duplicate_cells(s.triangles)
    if dup.size:
        keep = np.ones(s.n_cells, bool)
        keep[dup] = False
        changes.append(f"removed {dup.size} duplicate triangles")
        s = s.select_cells(keep, compact=False)
    deg = degenerate_triangles(s.points, s.triangles)
    if deg.size:
        s = _split_collinear(s, deg, changes)
        deg = degenerate_triangles(s.points, s.triangles)
        if deg.size:
            keep = np.ones(s.n_cells, bool)
            keep[deg] = False
            changes.append(f"removed {deg.size} zero-area triangles")
            s = s.select_cells(keep, compact=False)
    used = np.unique(s.triangles)
    if len(used) < s.n_points:
        changes.append(f"removed {s.n_points - len(used)} unreferenced points")
        s = s.select_cells(np.ones(s.n_cells, bool), compact=True)
    info = topology.edge_info(s.triangles)
    if (info.counts > 2).any():
        return s  # orientation is undefined on non-manifold edges; reported by the caller
    if info.inconsistent.any():
        import igl

        ff, _ = igl.bfs_orient(np.ascontiguousarray(s.triangles, np.int64))
        flipped = int((np.asarray(ff) != s.triangles).any(1).sum())
        s.triangles = np.asarray(ff, np.int64)
        changes.append(f"re-oriented {flipped} triangles consistently")
        info = topology.edge_info(s.triangles)
    from cardiomesh_cli.validate import misoriented_components

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    flip = misoriented_components(s.points, s.triangles, info, (n, lab))
    if len(flip):
        sel = np.isin(lab, flip)
        s.triangles[sel] = s.triangles[sel][:, [0, 2, 1]]
        changes.append(f"flipped {len(flip)} inward-oriented closed component(s) outward ({int(sel.sum())} triangles)")
    return s


def repair_volume(m, changes: list[str]):
    import numpy as np

    from cardiomesh_cli import topology

    m = m.copy()
    if m.cell_type == "tetra":
        vol = topology.tet_volumes(m.points, m.cells)
        inv = vol < 0
        if inv.any():
            m.cells[inv] = m.cells[inv][:, [0, 2, 1, 3]]
            changes.append(f"reordered {int(inv.sum())} inverted tetrahedra")
    return m


def repair_mesh(mesh):
    """Return (repaired mesh, list of changes)."""
    from cardiomesh_cli.mesh import Surface

    changes: list[str] = []
    if isinstance(mesh, Surface):
        return repair_surface(mesh, changes), changes
    return repair_volume(mesh, changes), changes


def command(
    input: InputFile,
    output: Output,
    skip_self_intersections: Annotated[bool, typer.Option("--skip-self-intersections", help="Do not test the result for self-intersections.")] = False,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Merge coincident vertices, remove duplicate and degenerate triangles, orient
    consistently and outward, reorder inverted tetrahedra; say what changed.

    What cannot be repaired (non-finite coordinates, non-manifold edges,
    self-intersections) is named and the command exits 2 without writing.
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import MeshError
    from cardiomesh_cli.options import load_mesh, save
    from cardiomesh_cli.validate import failures

    mesh = load_mesh(input, tags_array)
    pre = failures(mesh, ["finite"])
    if pre:
        raise MeshError(f"cannot repair: {pre[0]}", input)
    fixed, changes = repair_mesh(mesh)
    reqs = ["manifold", "oriented", "no_degenerate", "no_duplicate_cells", "no_inverted"]
    if not skip_self_intersections:
        reqs.append("no_self_intersections")
    left = failures(fixed, reqs)
    for c in changes:
        info(f"{input}: {c}")
    if left:
        raise MeshError("cannot repair: " + "; ".join(left), input)
    if not changes:
        info(f"{input}: nothing to repair")
    save(fixed, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="repair", summary="Repair duplicates, degenerate cells, orientation and inverted tets; report changes.",
                command=command, function=repair_mesh)
