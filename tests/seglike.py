"""Segmentation-like test surfaces, built in the test (no shared data).

``capped_cavity()`` is what a CT/MR segmentation gives after a user closed a valve
plane by hand: a voxel-mask ellipsoid on a 1 mm grid turned into a surface by
flying edges, a few windowed-sinc passes (the staircase partly remains), cut by a
plane and closed by a fan cap over the jagged (staircase) cut border.  Tag 1 is
the wall, tag 10 the cap; closed, manifold, outward oriented.

The defect variants add, each on its own, what real segmentations deliver: a
flipped cap, a non-manifold fin, a cap whose border vertices are duplicated
(coincident vertices), tiny islands, a small fold (self-intersection).
Everything is deterministic and takes a fraction of a second.
"""

from __future__ import annotations

import numpy as np

WALL, CAP = 1, 10


def _voxel_surface(axes=(12.0, 10.0, 18.0), spacing=1.0, smoothing_passes=8):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk, vtk_to_numpy

    a, b, c = axes
    n = int(np.ceil(max(axes) / spacing)) + 3
    x = np.arange(-n, n + 1) * spacing
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    # an off-centre, slightly tilted ellipsoid so that the staircase is irregular
    mask = (((X - 0.3) / a) ** 2 + ((Y + 0.2) / b) ** 2 + ((Z - 0.1 * X) / c) ** 2 <= 1.0).astype(np.uint8)
    img = vtk.vtkImageData()
    img.SetDimensions(*mask.shape)
    img.SetSpacing(spacing, spacing, spacing)
    img.SetOrigin(x[0], x[0], x[0])
    img.GetPointData().SetScalars(numpy_to_vtk(mask.ravel(order="F"), deep=True))
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(img)
    fe.SetValue(0, 0.5)
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    sm = vtk.vtkWindowedSincPolyDataFilter()
    sm.SetInputConnection(fe.GetOutputPort())
    sm.SetNumberOfIterations(smoothing_passes)
    sm.SetPassBand(0.1)
    sm.NormalizeCoordinatesOn()
    sm.Update()
    poly = sm.GetOutput()
    P = vtk_to_numpy(poly.GetPoints().GetData()).astype(np.float64)
    F = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).reshape(-1, 3).astype(np.int64)
    return P, F


def _orient_outward(P, F):
    from cardiomesh_cli.kernels.topology import signed_volume

    return F[:, [0, 2, 1]] if signed_volume(P, F) < 0 else F


def _cut(P, F, origin, normal):
    """Keep the part of the surface below the plane; triangles crossing it are cut
    exactly at the plane (as a clip filter does), which leaves a jagged border."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    d = (P - np.asarray(origin, float)) @ normal
    d[np.abs(d) < 1e-9] = -1e-9  # no vertex exactly on the plane
    inside = d < 0
    n_in = inside[F].sum(1)
    keep = F[n_in == 3]
    cross = F[(n_in == 1) | (n_in == 2)]
    new_pts: list[np.ndarray] = []
    edge_point: dict[tuple[int, int], int] = {}

    def cut_point(i, j):
        key = (min(i, j), max(i, j))
        if key not in edge_point:
            t = d[i] / (d[i] - d[j])
            new_pts.append(P[i] + t * (P[j] - P[i]))
            edge_point[key] = len(P) + len(new_pts) - 1
        return edge_point[key]

    out = [keep]
    for tri in cross:  # a loop over the cut band only (one ring of triangles)
        ins = inside[tri]
        # rotate so that the lone vertex (inside if one inside, outside if two) is first
        lone = np.flatnonzero(ins) if ins.sum() == 1 else np.flatnonzero(~ins)
        r = int(lone[0])
        a, b, c = tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]
        pab, pac = cut_point(a, b), cut_point(a, c)
        if ins.sum() == 1:
            out.append(np.array([[a, pab, pac]]))
        else:
            out.append(np.array([[pab, b, c], [pab, c, pac]]))
    P2 = np.vstack([P, np.array(new_pts).reshape(-1, 3)])
    F2 = np.vstack(out)
    used = np.unique(F2)
    remap = np.full(len(P2), -1, np.int64)
    remap[used] = np.arange(len(used))
    return P2[used], remap[F2]


def _fan_cap(P, F):
    from cardiomesh_cli.kernels.topology import boundary_loops

    loops = boundary_loops(F)
    assert len(loops) == 1, f"expected one cut border, got {len(loops)}"
    loop = np.asarray(loops[0], np.int64)
    centre = P[loop].mean(0)
    ci = len(P)
    cap = np.stack([np.roll(loop, -1), loop, np.full(len(loop), ci)], 1)
    # wind the cap like the wall: a wall edge (u, v) on the border is used as (v, u) by the cap
    he = {(int(u), int(v)) for u, v in F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)}
    if (int(cap[0, 0]), int(cap[0, 1])) in he:
        cap = cap[:, [1, 0, 2]]
    return np.vstack([P, centre]), np.vstack([F, cap]), len(F)


def capped_cavity(axes=(12.0, 10.0, 18.0), spacing=1.0, cut_height=9.0, tilt=(0.15, 0.05),
                  smoothing_passes=8, remeshed=None):
    """A clean segmentation-like capped cavity: Surface with tags 1 (wall) and 10 (cap).
    ``remeshed``: remesh it at this size first (what ``cardiomesh remesh`` makes of it)."""
    from cardiomesh_cli.mesh import Surface

    if remeshed is not None:
        from cardiomesh_cli.algorithms.remeshing import remesh_surface

        return remesh_surface(capped_cavity(axes, spacing, cut_height, tilt, smoothing_passes), float(remeshed))

    P, F = _voxel_surface(axes, spacing, smoothing_passes)
    F = _orient_outward(P, F)
    P, F = _cut(P, F, (0.0, 0.0, cut_height), (tilt[0], tilt[1], 1.0))
    P, F, n_wall = _fan_cap(P, F)
    tags = np.full(len(F), WALL, np.int32)
    tags[n_wall:] = CAP
    return Surface(P, F, tags)


def flipped_cap(**kw):
    """The cap wound opposite to the wall (as caps added by hand often are)."""
    s = capped_cavity(**kw)
    cap = s.tags == CAP
    s.triangles[cap] = s.triangles[cap][:, [0, 2, 1]]
    return s


def with_fin(**kw):
    """A two-triangle fin standing on one wall edge: a non-manifold edge (3 triangles)."""
    from cardiomesh_cli.kernels import topology

    s = capped_cavity(**kw)
    wall = np.flatnonzero(s.tags == WALL)
    t = int(wall[len(wall) // 3])
    a, b = s.triangles[t, 0], s.triangles[t, 1]
    n = topology.triangle_normals(s.points, s.triangles[[t]])[0]
    mid = 0.5 * (s.points[a] + s.points[b])
    tip1, tip2 = mid + 2.0 * n, mid + 2.0 * n + (s.points[b] - s.points[a])
    k = s.n_points
    s.points = np.vstack([s.points, tip1, tip2])
    s.triangles = np.vstack([s.triangles, [[a, b, k], [b, k + 1, k]]])
    s.tags = np.concatenate([s.tags, [WALL, WALL]]).astype(np.int32)
    return s


def with_coincident_vertices(**kw):
    """The cap stored as a separate piece: its border vertices are copies of the wall's."""
    s = capped_cavity(**kw)
    cap = s.tags == CAP
    border = np.intersect1d(s.triangles[cap].ravel(), s.triangles[~cap].ravel())
    copy = np.arange(s.n_points)
    copy[border] = s.n_points + np.arange(len(border))
    s.points = np.vstack([s.points, s.points[border]])
    s.triangles[cap] = copy[s.triangles[cap]]
    return s


def with_islands(n=3, radius=0.4, **kw):
    """``n`` tiny closed blobs (octahedra of ``radius`` mm) floating outside the cavity."""
    s = capped_cavity(**kw)
    octa_p = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    octa_f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    top = s.points.max(0)
    P, F, T = [s.points], [s.triangles], [s.tags]
    k = s.n_points
    for i in range(n):
        c = top + np.array([3.0 + 2.0 * i, 3.0, 0.0])
        P.append(c + radius * octa_p)
        F.append(octa_f + k)
        T.append(np.full(8, WALL, np.int32))
        k += 6
    s.points, s.triangles, s.tags = np.vstack(P), np.vstack(F), np.concatenate(T).astype(np.int32)
    return s


def with_fold(**kw):
    """A small fold: one wall vertex dragged across its neighbour (and a little inward)
    while the neighbour is lifted, so that their triangles cross: a self-intersection
    of a few triangle pairs."""
    from cardiomesh_cli.kernels import topology

    s = capped_cavity(**kw)
    wall_pts = np.unique(s.triangles[s.tags == WALL])
    # a wall vertex at mid-height on the +x side, away from the cap
    p = s.points[wall_pts]
    v = int(wall_pts[np.argmax(p[:, 0] - np.abs(p[:, 2]))])
    ring = np.unique(s.triangles[(s.triangles == v).any(1)])
    ring = ring[ring != v]
    nrm = topology.vertex_normals(s.points, s.triangles)
    far = int(ring[np.argmax(np.linalg.norm(s.points[ring] - s.points[v], axis=1))])
    L = float(np.linalg.norm(s.points[far] - s.points[v]))
    P = s.points
    P[v], P[far] = P[v] + 2.5 * (P[far] - P[v]) - 0.3 * L * nrm[v], P[far] + 0.3 * L * nrm[far]
    return s


def touching_chambers(**kw):
    """Two cavities (the second the mirror image of the first) touching at one vertex,
    shared by both: a non-manifold vertex, as when two chambers' masks touch."""
    s = capped_cavity(**kw)
    v = int(np.argmax(s.points[:, 0]))
    mirror = s.points.copy()
    mirror[:, 0] = 2.0 * s.points[v, 0] - mirror[:, 0]
    n = s.n_points
    ids = np.arange(n) + n
    ids[v] = v  # the touching vertex is shared
    tris2 = ids[s.triangles][:, [0, 2, 1]]  # a mirror image: reverse the winding to stay outward
    s.points = np.vstack([s.points, mirror])
    s.triangles = np.vstack([s.triangles, tris2])
    s.tags = np.concatenate([s.tags, s.tags + 1]).astype(np.int32)  # second chamber: tags 2 and 11
    return s


DEFECTS = {
    "flipped_cap": flipped_cap,
    "fin": with_fin,
    "coincident_vertices": with_coincident_vertices,
    "islands": with_islands,
    "fold": with_fold,
    "touching_chambers": touching_chambers,
}
