"""cardiomesh transform: rigid motions and scaling of a mesh, e.g. to place a
template (an aortic root, an atrium) on a chamber's orifice before a connection."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def rotation_matrix(axis, degrees: float):
    """Right-handed rotation by ``degrees`` about ``axis`` (a 3-vector or 'x'/'y'/'z')."""
    import numpy as np

    from cardiomesh_cli.errors import InputError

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

    from cardiomesh_cli.mesh import Surface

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
                   align_ring: str | None = None, to=None, path=None):
    """Scale (about the origin), then each rotation in turn (``(axis, degrees,
    centre)``; centre None = origin), then translate; then, with ``align_ring``,
    the rigid motion that puts that boundary ring's centroid on ``to[0]`` and its
    normal (as ``cardiomesh rings`` reports it) along ``to[1]``.
    Returns (mesh, 4x4 affine matrix applied)."""
    import numpy as np

    from cardiomesh_cli.errors import InputError

    A = np.eye(3)
    b = np.zeros(3)
    R = np.eye(3)  # the orthogonal part, for vector arrays
    if scale is not None:
        if not np.isfinite(scale) or scale == 0:
            raise InputError(f"--scale must be a non-zero number (got {scale})")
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
        from cardiomesh_cli.mesh import Surface
        from cardiomesh_cli.rings import extract_rings, select_ring

        if to is None:
            raise InputError("--align-ring needs --to X,Y,Z:NX,NY,NZ")
        if not isinstance(moved, Surface):
            raise InputError("--align-ring works on surfaces (boundary rings)", path)
        ring = select_ring(extract_rings(moved), align_ring, path, what="align-ring")
        target, normal = np.asarray(to[0], float), np.asarray(to[1], float)
        if not np.linalg.norm(normal) > 0:
            raise InputError("--to: the normal NX,NY,NZ has zero length")
        Q = rotation_between(ring.normal, normal)
        c = ring.centroid
        A, b, R = Q @ A, Q @ (b - c) + target, Q @ R
        moved = _apply(mesh, A, b, R)
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = A, b
    return moved, M


def _parse_rotation(text: str):
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import parse_point

    body, _, centre = text.partition("@")
    axis, sep, deg = body.rpartition(":")
    if not sep or not axis:
        raise InputError(f"--rotate {text!r} is not AXIS:DEGREES[@X,Y,Z]", hint="e.g. --rotate z:30 or --rotate 0,1,1:45@0,0,-6")
    try:
        degrees = float(deg)
    except ValueError:
        raise InputError(f"--rotate {text!r}: {deg!r} is not a number of degrees") from None
    ax = axis.strip()
    if ax.lower() not in ("x", "y", "z"):
        try:
            ax = parse_point(ax, "--rotate axis")
        except InputError:
            raise InputError(f"--rotate {text!r}: axis {ax!r} is not x, y, z or NX,NY,NZ") from None
    return ax, degrees, (parse_point(centre, "--rotate centre") if centre else None)


def _parse_target(text: str):
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import parse_point

    p, sep, n = text.partition(":")
    if not sep:
        raise InputError(f"--to {text!r} is not X,Y,Z:NX,NY,NZ", hint="the ring's new centroid, then its new normal")
    return parse_point(p, "--to point"), parse_point(n, "--to normal")


def command(
    input: InputFile,
    output: Output,
    translate: Annotated[Optional[str], typer.Option("--translate", metavar="X,Y,Z", help="Move by this vector (file units, e.g. mm); applied after --scale and --rotate.")] = None,
    rotate: Annotated[Optional[list[str]], typer.Option("--rotate", metavar="AXIS:DEG[@X,Y,Z]", help="Rotate by DEG degrees (right-handed) about AXIS (x, y, z or NX,NY,NZ) through the point X,Y,Z (file units; default the origin); repeatable, applied in order after --scale.")] = None,
    scale: Annotated[Optional[float], typer.Option("--scale", metavar="FACTOR", help="Multiply every coordinate by S about the origin (dimensionless; negative mirrors through the origin, the cells are re-ordered so orientation is kept); applied first.")] = None,
    align_ring: Annotated[Optional[str], typer.Option("--align-ring", metavar="SEL", help="Last: the rigid motion that puts this boundary ring (R1.. as 'cardiomesh rings' labels them, near:X,Y,Z in file units, or tag:T) at --to.")] = None,
    to: Annotated[Optional[str], typer.Option("--to", metavar="X,Y,Z:NX,NY,NZ", help="With --align-ring: the ring's new centroid (file units) and new normal direction (the ring normal as 'cardiomesh rings' reports it, right-handed with the ring order).")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Translate, rotate, scale a surface or volume mesh, or align one of its
    boundary rings with a target position and direction (e.g. to place an aortic
    root or an atrium template on a ventricle's orifice before 'connect surfaces').

    Order: --scale, each --rotate in turn, --translate, then --align-ring.  Tags
    and arrays are kept; 3-component float arrays (normals, displacements) are
    turned with the mesh.  The applied 4x4 matrix is reported and recorded in the
    output's provenance.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.options import load_mesh, parse_point, save

    if to is not None and align_ring is None:
        raise InputError("--to needs --align-ring SEL")
    if translate is None and not rotate and scale is None and align_ring is None:
        raise InputError("nothing to do", hint="give --translate, --rotate, --scale or --align-ring")
    tr = parse_point(translate, "--translate") if translate is not None else None
    rots = [_parse_rotation(r) for r in rotate or []]
    target = _parse_target(to) if to is not None else None
    mesh = load_mesh(input, tags_array)
    out, M = transform_mesh(mesh, tr, rots, scale, align_ring, target, path=input)
    console.info("matrix " + "; ".join(" ".join(f"{v:.6g}" for v in row) for row in M[:3]))
    reqs = ["finite"] if isinstance(out, Surface) else ["finite", "no_inverted"]
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs,
         extra={"matrix": [[round(float(v), 12) for v in row] for row in M]})


plugin = Plugin(path="transform", summary="Translate, rotate, scale a mesh or align a boundary ring with a target.",
                command=command, function=transform_mesh,
                requires={"input": ("mesh", "finite")})  # the input's defect, named as such
