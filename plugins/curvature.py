"""cardiomesh curvature: mean, Gaussian or principal curvature as a point array."""

from __future__ import annotations

from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.api import lazy
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def command(
    input: InputFile,
    output: Output,
    kind: Annotated[str, typer.Option("--kind", help="mean = (κ_max+κ_min)/2, gaussian = κ_max·κ_min (angle defect / area), min = κ_min, max = κ_max. Units 1/length (gaussian 1/length²).")] = "mean",
    name: Annotated[str, typer.Option("--name", help="Name of the point array to write.", show_default=False)] = "",
    absolute: Annotated[bool, typer.Option("--absolute", help="Write |curvature| (e.g. for a mesh size with a fractional exponent).")] = False,
    radius: Annotated[int, typer.Option("--radius", min=1, max=100, help="Neighbourhood of the fit (quadric, libigl), in rings of vertices ≈ average edge lengths (larger = smoother, less noise, more bias). quadric weights the rings by a radius-step random walk; libigl weights them equally, so at the same radius libigl smooths noise about twice as much (quadric ≈ libigl's noise level at --radius 10). 1 to 100.")] = 5,
    smooth_iterations: Annotated[int, typer.Option("--smooth-iterations", min=0, max=1000, help="Averaging passes applied to the result (0 = none; at most 1000).")] = 0,
    method: Annotated[str, typer.Option("--method", help="quadric = weighted least-squares fit of the height over the tangent plane at each vertex (a x² + b xy + c y² + d x + e y, curvatures of the fitted graph), vectorised (default); libigl = libigl's principal_curvature quadric fit (same idea, unweighted rings; ~5× slower, for comparison); discrete = one-ring cotangent/angle-defect operators (fast, noisier on irregular meshes).")] = "quadric",
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Point curvature of a triangle surface (local quadric fitting; Gaussian from
    the angle defect).  Signed with respect to the triangles' orientation: a sphere
    with outward normals has mean curvature +1/R; a concave region is negative.
    Isolated failures of the fit are filled from neighbouring values.
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.algorithms.curvature import CURVATURE_KINDS, CURVATURE_METHODS
    from cardiomesh_cli.options import load_surface, save, tune_process

    tune_process()  # no BLAS products here: one BLAS thread, freed memory kept for the next arrays
    if kind not in CURVATURE_KINDS:
        raise InputError(f"--kind {kind!r}: not one of {', '.join(CURVATURE_KINDS)}")
    s = load_surface(input, tags_array)
    array = name or f"{kind}_curvature"
    if method not in CURVATURE_METHODS:
        raise InputError(f"--method {method!r}: use one of {', '.join(CURVATURE_METHODS)}")
    from cardiomesh_cli.algorithms.curvature import surface_curvature
    out = surface_curvature(s, kind, array, absolute, radius, smooth_iterations, method)
    v = out.point_data[array]
    info(f"{array}: min {v.min():.6g}, median {float(__import__('numpy').median(v)):.6g}, max {v.max():.6g}")
    save(out, output, inputs=[input], force=force, tags_array=tags_array)


plugin = Plugin(path="curvature", summary="Mean, Gaussian or principal curvature as a point array.",
                command=command, function=lazy("surface_curvature"),
                requires={"input": ('surface', 'finite', 'no_degenerate', 'manifold')})
