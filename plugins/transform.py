"""cardiomesh transform: rigid motions and scaling of a mesh, e.g. to place a
template (an aortic root, an atrium) on a chamber's orifice before a connection."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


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
    from cardiomesh_cli.options import load_mesh, parse_point, reporting, save

    if to is not None and align_ring is None:
        raise InputError("--to needs --align-ring SEL")
    if translate is None and not rotate and scale is None and align_ring is None:
        raise InputError("nothing to do", hint="give --translate, --rotate, --scale or --align-ring")
    tr = parse_point(translate, "--translate") if translate is not None else None
    rots = [_parse_rotation(r) for r in rotate or []]
    target = _parse_target(to) if to is not None else None
    mesh = load_mesh(input, tags_array)
    with reporting(input):
        from cardiomesh_cli.algorithms.transform import transform_mesh
        out, M = transform_mesh(mesh, tr, rots, scale, align_ring, target)
    console.info("matrix " + "; ".join(" ".join(f"{v:.6g}" for v in row) for row in M[:3]))
    reqs = ["finite"] if isinstance(out, Surface) else ["finite", "no_inverted"]
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=reqs,
         extra={"matrix": [[round(float(v), 12) for v in row] for row in M]})


plugin = Plugin(path="transform", summary="Translate, rotate, scale a mesh or align a boundary ring with a target.",
                command=command, function=lazy("transform_mesh"),
                requires={"input": ("mesh", "finite")})  # the input's defect, named as such
