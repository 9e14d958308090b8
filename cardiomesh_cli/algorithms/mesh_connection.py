"""Mesh connection (Fedele & Quarteroni, Section 2.4.1): join two tetrahedral meshes
by a conforming connecting mesh between matching boundary regions."""

from __future__ import annotations

import numpy as np
from ..errors import InputError, MeshError
from ..mesh import Surface, VolumeMesh
from .tetrahedral_meshing import CONFORMING_REQUIREMENTS, conforming_tetmesh
from ..kernels.topology import unique_sorted


# ----------------------------------------------------------------- mesh-connection (paper §2.4.1)


def _connect_rings(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Band of n1 + n2 triangles between two ordered, co-rotating rings, indices into
    vstack([p1, p2]) (the surface connection of ``cardiomesh_cli.connection``)."""
    from .surface_connection import connect_rings

    return np.asarray(connect_rings(p1, p2, reverse2=False), np.int64).reshape(-1, 3)


def _remesh_walls(s: Surface, size: float, wall_tags: list[int]) -> Surface:
    """Remesh only the wall triangles at edge length ``size``, every other triangle
    and point bit-identical (``cardiomesh_cli.remesh.remesh_surface``)."""
    from .remeshing import remesh_surface

    return remesh_surface(s, float(size), tags=[int(t) for t in wall_tags])


def ring_pair_costs(r1: list, r2: list) -> np.ndarray:
    """Mean distance between rings (symmetric: mean of both one-sided means)."""
    from scipy.spatial import cKDTree

    cost = np.zeros((len(r1), len(r2)))
    for i, a in enumerate(r1):
        for j, b in enumerate(r2):
            d1 = cKDTree(b.points).query(a.points)[0].mean()
            d2 = cKDTree(a.points).query(b.points)[0].mean()
            cost[i, j] = 0.5 * (d1 + d2)
    return cost


def parse_pairs(text: str, r1: list, r2: list) -> list[tuple[int, int]]:
    """'1:2,2:1' or 'R1:R2,...' -> index pairs; each ring used once."""
    pairs = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if ":" not in part:
            raise InputError(f"pair: {part!r} is not I:J", param="pair")
        a, b = (x.strip().upper().lstrip("R") for x in part.split(":", 1))
        try:
            i, j = int(a) - 1, int(b) - 1
        except ValueError:
            raise InputError(f"pair: {part!r} is not I:J (ring numbers or labels R1, R2, ...)", param="pair") from None
        if not (0 <= i < len(r1) and 0 <= j < len(r2)):
            raise InputError(f"pair: {part!r} names a ring that does not exist "
                             f"({len(r1)} rings on mesh 1, {len(r2)} on mesh 2)", param="pair")
        pairs.append((i, j))
    if sorted(p[0] for p in pairs) != list(range(len(r1))) or sorted(p[1] for p in pairs) != list(range(len(r2))):
        raise InputError(f"pair must use each of the {len(r1)} rings of each mesh exactly once", param="pair")
    return pairs


def check_size(size: float) -> None:
    if not size > 0:
        raise InputError(f"size must be positive (got {size})", param="size")


def _boundary_surface_of(m: VolumeMesh, name: str, which: str) -> Surface:
    from ..kernels import topology

    if m.cell_type != "tetra":
        raise InputError(f"{which} is hexahedral; mesh-connection needs tetrahedra", param=name)
    if m.n_faces == 0 or m.face_tags is None:
        raise InputError(f"{which} has no tagged boundary triangles", param=name,
                         hint="mesh it with 'cardiomesh tetmesh', which writes them")
    info = topology.edge_info(m.faces)
    nb = int((info.counts == 1).sum())
    if nb:
        raise MeshError(f"the boundary surface of {which} is open ({nb} boundary edges)", param=name,
                        hint="mesh-connection needs closed input meshes")
    return Surface(m.points, m.faces, m.face_tags)


def connect_meshes(m1: VolumeMesh, m2: VolumeMesh, tags1: list[int], tags2: list[int], size: float,
                   pair: str = "auto", volume_tags: list[int] | None = None, wall_tags: list[int] | None = None,
                   threads: int = 1) -> tuple[VolumeMesh, dict]:
    """Mesh-connection (paper §2.4.1): join two tetrahedral meshes by a conforming
    connecting mesh Ω3 between the regions ``tags1`` of Ω1 and ``tags2`` of Ω2.

    1. extract T1 ⊂ ∂Ω1 and T2 ⊂ ∂Ω2; 2. their rings (same count n, else exit 2);
    3. pair the rings (minimum mean distance, or ``pair``), connect each pair with
    the surface connection into a wall Σw^j with its own tag; Σ3 = T1 ∪ T2 ∪ walls;
    4. remesh only the walls at ``size``; 5. mesh Σ3 conformingly; 6. merge
    Ω1, Ω2, Ω3 removing the repeated points.  Returns (mesh, report).  An error about
    one of the inputs names it as parameter ``m1`` or ``m2``."""
    from scipy.optimize import linear_sum_assignment

    from ..kernels import topology
    from ..kernels.rings import extract_rings
    from ..validate import failures

    check_size(size)
    s1 = _boundary_surface_of(m1, "m1", "mesh 1")
    s2 = _boundary_surface_of(m2, "m2", "mesh 2")
    for s, tags, name, k in ((s1, tags1, "m1", 1), (s2, tags2, "m2", 2)):
        if not tags:
            raise InputError(f"tags{k}: give the tags of the region to connect", param=(f"tags{k}", name))
        missing = sorted(set(tags) - set(unique_sorted(s.tags).tolist()))
        if missing:
            raise InputError(f"tags{k}: tag {', '.join(map(str, missing))} not on the boundary", param=(f"tags{k}", name),
                             hint="boundary tags: " + ", ".join(map(str, unique_sorted(s.tags).tolist())))
    T1 = s1.select_cells(np.isin(s1.tags, tags1))
    T2 = s2.select_cells(np.isin(s2.tags, tags2))
    r1, r2 = extract_rings(T1), extract_rings(T2)
    if len(r1) != len(r2):
        raise InputError(f"the regions to connect are not topologically equivalent: tags {','.join(map(str, tags1))} "
                         f"of mesh 1 have {len(r1)} boundary rings, tags {','.join(map(str, tags2))} of mesh 2 have {len(r2)}",
                         hint="mesh-connection needs the same number of rings on both")
    if not r1:
        raise InputError("the selected regions have no boundary ring (they are closed surfaces)", param="m1")
    if pair in (None, "", "auto"):
        cost = ring_pair_costs(r1, r2)
        rows, cols = linear_sum_assignment(cost)
        pairs = [(int(i), int(j)) for i, j in zip(rows, cols)]
    else:
        pairs = parse_pairs(pair, r1, r2)
    n = len(pairs)
    # tags: walls after every surface tag, volumes: keep Ω1/Ω2's unless told
    all_face = set(unique_sorted(s1.tags).tolist()) | set(unique_sorted(s2.tags).tolist())
    if wall_tags is None or len(wall_tags) == 0:
        wall_tags = [max(all_face) + 1 + j for j in range(n)]
    if len(wall_tags) != n:
        raise InputError(f"wall_tags needs {n} tags (one per ring pair), got {len(wall_tags)}", param="wall_tags")
    if set(wall_tags) & all_face or len(set(wall_tags)) != n:
        raise InputError(f"wall_tags {','.join(map(str, wall_tags))} must be new, distinct tags", param="wall_tags",
                         hint="surface tags in use: " + ", ".join(map(str, sorted(all_face))))
    vt1 = m1.volume_tags if m1.volume_tags is not None else np.ones(m1.n_cells, np.int32)
    vt2 = m2.volume_tags if m2.volume_tags is not None else np.ones(m2.n_cells, np.int32)
    if volume_tags:
        if len(volume_tags) != 3 or len(set(volume_tags)) != 3:
            raise InputError("volume_tags needs three distinct tags A,B,C (mesh 1, mesh 2, connection)", param="volume_tags")
        vt1 = np.full(m1.n_cells, volume_tags[0], np.int32)
        vt2 = np.full(m2.n_cells, volume_tags[1], np.int32)
        vt3 = volume_tags[2]
    else:
        if set(unique_sorted(vt1).tolist()) & set(unique_sorted(vt2).tolist()):
            vt2 = np.full(m2.n_cells, int(vt1.max()) + 1, np.int32)
        vt3 = int(max(vt1.max(), vt2.max())) + 1

    # Σ3 = flip(T1) ∪ flip(T2) ∪ walls (T1, T2 face into the gap: outward from Ω1, Ω2)
    off = T1.n_points
    pts = np.vstack([T1.points, T2.points])
    parts = [T1.triangles[:, ::-1], T2.triangles[:, ::-1] + off]
    ptags = [T1.tags, T2.tags]
    for j, (a, b) in enumerate(pairs):  # loop over ring pairs (few)
        ra, rb = r1[a], r2[b]
        ia = ra.vertices
        ib = rb.vertices + off
        if np.dot(ra.normal, rb.normal) < 0:  # co-rotating rings for the connection
            ib = ib[::-1]
        band = _connect_rings(pts[ia], pts[ib])
        ids = np.concatenate([ia, ib])
        band = ids[band]
        # orient the band against the flipped regions: a ring edge must be traversed
        # in opposite directions by the band and by the region
        region = np.vstack(parts[:2])
        he_r = set(map(tuple, topology.halfedges(region).tolist()))
        he_b = topology.halfedges(band).tolist()
        same = sum(1 for e in he_b if tuple(e) in he_r)
        if same > 0:
            band = band[:, ::-1]
        parts.append(band)
        ptags.append(np.full(len(band), wall_tags[j], np.int32))
    sigma3 = Surface(pts, np.vstack(parts), np.concatenate(ptags))
    probs = failures(sigma3, ("closed", "manifold", "oriented"))
    if probs:
        raise MeshError(f"the connecting surface Σ3 is not a closed oriented surface: {probs[0]}",
                        hint="check the ring pairing (`pair`)", param=("pair", "m1"))
    # step 4: remesh the walls only
    sigma3 = _remesh_walls(sigma3, size, wall_tags)
    # the regions must be untouched (bit-identical) or the meshes would not conform
    keepmask = ~np.isin(sigma3.tags, wall_tags)
    used = unique_sorted(sigma3.triangles[keepmask])
    ref = np.unique(np.vstack([T1.points, T2.points]), axis=0)
    got = np.unique(sigma3.points[used], axis=0)
    if len(got) != len(ref) or not np.array_equal(got, ref):
        raise MeshError("remeshing the walls changed the connected regions", param="m1")
    probs = failures(sigma3, CONFORMING_REQUIREMENTS + ("oriented",))
    if probs:
        raise MeshError(f"the connecting surface Σ3 is not valid after remeshing the walls: {probs[0]}",
                        hint="a smaller `size`, or rings closer together", param=("size", "m1"))
    # step 5: Ω3, conforming to Σ3
    m3 = conforming_tetmesh(sigma3, size, None, vt3, threads=threads)
    # step 6: merge, removing the repeated points (bit-identical at T1, T2 and the rings)
    allp = np.vstack([m1.points, m2.points, m3.points])
    uniq, first, inv = np.unique(allp, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(first, kind="stable")  # keep the input point order: Ω1's points first
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    gid = rank[inv]
    P = allp[first[order]]
    o2, o3 = m1.n_points, m1.n_points + m2.n_points
    cells = np.vstack([gid[m1.cells], gid[m2.cells + o2], gid[m3.cells + o3]])
    vtags = np.concatenate([vt1, vt2, np.full(m3.n_cells, vt3, np.int32)]).astype(np.int32)
    wall = np.isin(m3.face_tags, wall_tags)
    faces = np.vstack([gid[m1.faces], gid[m2.faces + o2], gid[m3.faces[wall] + o3]])
    ftags = np.concatenate([m1.face_tags, m2.face_tags, m3.face_tags[wall]]).astype(np.int32)
    out = VolumeMesh(P, cells, "tetra", vtags, faces, ftags, tags_source=m1.tags_source)
    # the result must conform: T1, T2 interior (two tets each), boundary = the rest + walls
    bnd, over = topology.tet_boundary_faces(cells)
    if over.size:
        raise MeshError(f"the merged mesh is not conforming ({over.size} faces in more than two tetrahedra)", param="m1")
    expect = np.vstack([gid[m1.faces[~np.isin(m1.face_tags, tags1)]], gid[m2.faces[~np.isin(m2.face_tags, tags2)] + o2],
                        gid[m3.faces[wall] + o3]])
    a = np.sort(bnd, axis=1)
    b = np.sort(expect, axis=1)
    if len(a) != len(b) or not np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])]):
        raise MeshError("the merged mesh is not conforming at the interfaces (hanging nodes)", param="m1")
    report = {"rings": n, "pairs": [(r1[i].label, r2[j].label) for i, j in pairs], "wall_tags": list(map(int, wall_tags)),
              "volume_tags": [sorted(set(vt1.tolist())), sorted(set(vt2.tolist())), int(vt3)],
              "connection_tets": int(m3.n_cells), "tets": int(out.n_cells)}
    return out, report
