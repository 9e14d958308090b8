"""Rigid motions and scaling of a mesh, e.g. to place a template (an aortic root, an
atrium) on a chamber's orifice before a connection: vector arrays turn with the
mesh, cells are re-ordered under a mirror so orientation is kept."""

from __future__ import annotations


def rotation_matrix(axis, degrees: float):
    """Right-handed rotation by ``degrees`` about ``axis`` (a 3-vector or 'x'/'y'/'z')."""
    import numpy as np

    from ..errors import InputError

    if isinstance(axis, str):
        key = axis.strip().lower()
        if key not in ("x", "y", "z"):
            raise InputError(f"rotation axis {axis!r} is not x, y, z or NX,NY,NZ")
        axis = np.eye(3)[" xyz".index(key) - 1]
    a = np.asarray(axis, float)
    n = np.linalg.norm(a)
    if not np.isfinite(n) or n == 0:
        raise InputError(f"rotation axis {axis!r} has zero length")
    a = a / n
    t = np.radians(float(degrees))
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


def rotation_between(u, v):
    """The smallest rotation taking unit direction ``u`` onto ``v`` (180° about a
    perpendicular axis when they are opposite)."""
    import numpy as np

    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    c = float(np.clip(u @ v, -1.0, 1.0))
    w = np.cross(u, v)
    s = float(np.linalg.norm(w))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
        return rotation_matrix(perp, 180.0)
    return rotation_matrix(w, np.degrees(np.arctan2(s, c)))


def _apply(mesh, linear, offset, rotation):
    """``x -> linear @ x + offset`` on the points; 3-component point/cell arrays
    (vectors such as normals or displacements) are turned by ``rotation``; cells
    are re-ordered when ``linear`` mirrors, so orientation and signed volumes keep
    their sign."""
    import numpy as np

    from ..mesh import Surface

    out = mesh.copy()
    out.points = np.ascontiguousarray(mesh.points @ linear.T + offset, np.float64)
    for data in (out.point_data, out.cell_data, getattr(out, "face_data", {})):
        for k, v in list(data.items()):
            v = np.asarray(v)
            if v.ndim == 2 and v.shape[1] == 3 and np.issubdtype(v.dtype, np.floating):
                data[k] = v @ rotation.T
    if np.linalg.det(linear) < 0:  # a mirror: keep outward normals outward, tets positive
        if isinstance(out, Surface):
            out.triangles = np.ascontiguousarray(out.triangles[:, ::-1])
        else:
            if out.cell_type == "tetra":
                out.cells = np.ascontiguousarray(out.cells[:, [0, 2, 1, 3]])
            else:
                out.cells = np.ascontiguousarray(out.cells[:, [0, 3, 2, 1, 4, 7, 6, 5]])
            if out.faces is not None and len(out.faces):
                out.faces = np.ascontiguousarray(out.faces[:, ::-1])
    return out


def transform_mesh(mesh, translate=None, rotate=(), scale: float | None = None,
                   align_ring: str | None = None, to=None):
    """Scale (about the origin), then each rotation in turn (``(axis, degrees,
    centre)``; centre None = origin), then translate; then, with ``align_ring``,
    the rigid motion that puts that boundary ring's centroid on ``to[0]`` and its
    normal (as ``cardiomesh rings`` reports it) along ``to[1]``.
    Returns (mesh, 4x4 affine matrix applied)."""
    import numpy as np

    from ..errors import InputError

    A = np.eye(3)
    b = np.zeros(3)
    R = np.eye(3)  # the orthogonal part, for vector arrays
    if scale is not None:
        if not np.isfinite(scale) or scale == 0:
            raise InputError(f"scale must be a non-zero number (got {scale})", param="scale")
        A = A * float(scale)
        b = b * float(scale)
        if scale < 0:
            R = -R
    for axis, deg, centre in rotate or ():
        Q = rotation_matrix(axis, deg)
        c = np.zeros(3) if centre is None else np.asarray(centre, float)
        A, b, R = Q @ A, Q @ (b - c) + c, Q @ R
    if translate is not None:
        b = b + np.asarray(translate, float)
    moved = _apply(mesh, A, b, R)
    if align_ring is not None:
        from ..mesh import Surface
        from ..kernels.rings import extract_rings, select_ring

        if to is None:
            raise InputError("align_ring needs `to` X,Y,Z:NX,NY,NZ", param=("align_ring", "to"))
        if not isinstance(moved, Surface):
            raise InputError("align_ring works on surfaces (boundary rings)", param="align_ring")
        ring = select_ring(extract_rings(moved), align_ring, None, what="align_ring")
        target, normal = np.asarray(to[0], float), np.asarray(to[1], float)
        if not np.linalg.norm(normal) > 0:
            raise InputError("to: the normal NX,NY,NZ has zero length", param="to")
        Q = rotation_between(ring.normal, normal)
        c = ring.centroid
        A, b, R = Q @ A, Q @ (b - c) + target, Q @ R
        moved = _apply(mesh, A, b, R)
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = A, b
    return moved, M
