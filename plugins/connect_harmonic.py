"""cardiomesh connect harmonic: the harmonic-connection algorithm (paper §2.1.3)."""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Force, Output, TagsArray

INPUT = ("surface", "finite", "no_degenerate", "manifold", "oriented")


class Registration(str, Enum):
    none = "none"
    centers = "centers"
    icp = "icp"


def connect_harmonic(s_in, s_ref, ring_in=None, ring_ref=None, registration: str = "icp", global_: bool = False,
                     fixed_tags=None, fixed_rings=None, size: float = 1.0, remesh_deformed: bool = False,
                     band_tag=None, report: dict | None = None):
    """Deform ``s_in`` so that one of its rings lands on a ring of ``s_ref``; connect them."""
    from cardiomesh_cli.algorithms.harmonic_connection import harmonic_connection

    return harmonic_connection(s_in, s_ref, ring_in, ring_ref, registration, global_, fixed_tags, fixed_rings,
                               size, remesh_deformed, band_tag, report)


def command(
    input: Annotated[str, typer.Argument(help="Σ_IN: the open surface to deform (e.g. a template atrium).", show_default=False)],
    reference: Annotated[str, typer.Argument(help="Σ_REF: the open reference surface, kept as it is (e.g. a patient's ventricle).", show_default=False)],
    output: Output,
    ring_in: Annotated[Optional[str], typer.Option("--ring-in", help="Ring Γ_IN of INPUT that is moved onto the reference: a label R1, R2, ... ('cardiomesh info'), near:X,Y,Z (file units), tag:T, or auto (default: the pair of rings with the smallest mean distance).")] = None,
    ring_ref: Annotated[Optional[str], typer.Option("--ring-ref", help="Ring Γ_REF of REFERENCE to attach to (same forms as --ring-in).")] = None,
    registration: Annotated[Registration, typer.Option("--registration", help="Rigid registration of Γ_IN onto Γ_REF applied to all of INPUT first: none; centers (translate the ring centroid onto the other's); icp (centres, then iterative closest points, also rotating).")] = Registration.icp,
    global_: Annotated[bool, typer.Option("--global", help="With --registration icp: a global registration (ring principal frames and FPFH features + RANSAC, seeded) before ICP, for an unknown orientation.")] = False,
    fixed_tags: Annotated[Optional[str], typer.Option("--fixed-tags", metavar="T,...", help="Tags of INPUT that must not deform (zero displacement, homogeneous Dirichlet on their border; e.g. vein or aorta outlets).")] = None,
    fixed_rings: Annotated[Optional[str], typer.Option("--fixed-rings", metavar="SEL,...", help="Other rings of INPUT held in place (zero displacement) instead of moving freely (homogeneous Neumann, the default); labels, near:X,Y,Z (file units) or tag:T, comma-separated (near: points separated by ';').")] = None,
    size: Annotated[float, typer.Option("--size", metavar="LENGTH", help="h: the deformed input is cut back to distance h from Γ_REF, and the connecting band (and, with --remesh-deformed, the deformed part) is remeshed at edge length h (file units).")] = ...,
    remesh_deformed: Annotated[bool, typer.Option("--remesh-deformed", help="Also remesh the deformed input (its fixed tags excepted) at edge length h.")] = False,
    tag: Annotated[Optional[int], typer.Option("--tag", help="Tag of the connecting band (default: one more than the largest tag; untagged inputs get tag 1 for INPUT and 2 for REFERENCE).")] = None,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Attach INPUT to REFERENCE by deforming one of INPUT's boundary rings onto
    one of REFERENCE's and extending the deformation harmonically over INPUT
    (harmonic-connection, Fedele & Quarteroni §2.1.3).

    Steps: rigid registration; the vector from each Γ_IN vertex to Γ_REF; the
    vector Laplace–Beltrami problem with that vector on Γ_IN, zero on the
    fixed tags and fixed rings, free (Neumann) elsewhere; warp; cut the warped
    input back to distance h from Γ_REF; connect the gap with the surface
    connection and remesh that band at h.  REFERENCE and the fixed tags come
    out bit-identical.  The result is checked (manifold, consistently
    oriented, no self-intersections; closed when both inputs were closed
    except at the connected rings) before it is written.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.kernels import quality
    from cardiomesh_cli.options import load_surface, parse_int_list, reporting, save
    s_in = load_surface(input, tags_array)
    s_ref = load_surface(reference, tags_array)
    tags = parse_int_list(fixed_tags, "--fixed-tags")
    rings = [r.strip() for r in (fixed_rings or "").split(",") if r.strip()] if fixed_rings else []
    rings = [r.replace(";", ",") for r in rings]
    report: dict = {}
    with console.step("harmonic connection"), reporting(input, files={"s_in": input, "s_ref": reference}):
        out = connect_harmonic(s_in, s_ref, ring_in, ring_ref, registration.value, global_, tags, rings, size,
                               remesh_deformed, tag, report)
    for n in report.get("notes", []):
        console.info(f"{input}: {n}")
    q = quality.triangle_quality(out.points, out.triangles)
    a, b = report.get("rings", ("?", "?"))
    console.info(f"moved {input} ring {a} onto {reference} ring {b} ({report.get('ring_correspondence')} "
                 f"correspondence): {out.n_cells} triangles, minimum quality {float(q.min()):.3f}")
    reqs = []  # the declared guarantees, and closed when both rings are the only ones
    from cardiomesh_cli.kernels.rings import extract_rings

    if len(extract_rings(s_in)) == 1 and len(extract_rings(s_ref)) == 1:
        reqs.append("closed")
    save(out, output, inputs=[input, reference], force=force, tags_array=tags_array, require=reqs)


plugin = Plugin(path="connect.harmonic", summary="Deform a surface's ring onto a reference ring and connect (harmonic-connection).",
                command=command, function=connect_harmonic, requires={"input": INPUT, "reference": INPUT},
                guarantees={"output": ("manifold", "oriented", "no_degenerate", "no_self_intersections")})
