"""cardiomesh refine: local refinement of a tetrahedral mesh by a point array (paper §2.4.2)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.plugin import VOLUME_GUARANTEES
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def refine_volume(mesh, array: str, alpha: float, beta: float, minimum: float, hausd=None, hgrad=None):
    """Refine where the current size exceeds h = max(minimum, alpha * f^beta), f the
    named point array.  Returns (mesh, report)."""
    from cardiomesh_cli.algorithms.mesh_refinement import refine_mesh

    f = mesh.point_data[array].astype(float).reshape(len(mesh.points), -1)[:, 0]
    return refine_mesh(mesh, f, alpha, beta, minimum, hausd, hgrad)


def command(
    input: InputFile,
    output: Output,
    alpha: Annotated[float, typer.Option("--alpha", help="α in h = max(m, α f^β) (units: length / f^β).", show_default=False)],
    beta: Annotated[float, typer.Option("--beta", help="β in h = max(m, α f^β) (dimensionless exponent).", show_default=False)],
    minimum: Annotated[float, typer.Option("--min", metavar="LENGTH", help="m in h = max(m, α f^β): the minimum mesh size (file units).", show_default=False)],
    array: Annotated[Optional[str], typer.Option("--array", help="Point array f of the mesh that drives the refinement, e.g. a distance from a region of interest (file units). Values ≤ 0 give the minimum size.", show_default=False)] = None,
    distance_to: Annotated[Optional[Path], typer.Option("--distance-to", help="Instead of --array: f = the distance from each point to this surface or polyline file (e.g. a valve from 'cardiomesh rings'), stored as the point array 'distance' (file units).")] = None,
    signed: Annotated[bool, typer.Option("--signed", help="With --distance-to a closed surface: signed distance, negative inside, so the whole inside gets the minimum size.")] = False,
    hausd: Annotated[Optional[float], typer.Option("--hausd", metavar="LENGTH", help="Maximum distance of refined boundary faces from the input boundary (file units; default MMG's, 1% of the bounding box).")] = None,
    hgrad: Annotated[Optional[float], typer.Option("--hgrad", help="Maximum ratio of the sizes of adjacent edges (default MMG's 1.3).")] = None,
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Refine a tetrahedral mesh locally (mesh-refinement, paper §2.4.2): the target
    size at each point is h = max(m, α f^β); only the tetrahedra whose current size
    (mean edge length) exceeds h at one of their vertices are refined, by MMG3D with
    the other tetrahedra held fixed, so the mesh away from the region is unchanged.
    Volume and surface tags are kept (MMG carries them as references); point
    arrays are interpolated onto the new points.  The result is checked (no
    inverted or zero-volume tetrahedra, conforming, every cell tagged).
    """
    import numpy as np

    from cardiomesh_cli import console
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.algorithms.mesh_refinement import check_parameters
    from cardiomesh_cli.options import load_volume, reporting, require_point_array, save

    with reporting(minimum="--min"):  # before reading the file
        check_parameters(alpha, beta, minimum)
    if (array is None) == (distance_to is None):
        raise InputError("give exactly one of --array and --distance-to")
    if signed and distance_to is None:
        raise InputError("--signed needs --distance-to")
    mesh = load_volume(input, tags_array)
    if mesh.cell_type != "tetra":
        raise InputError("is hexahedral; refine needs tetrahedra", input)
    if distance_to is not None:
        from cardiomesh_cli.reference import load_reference

        ref = load_reference(distance_to, signed=signed)
        with console.step(f"distance from {mesh.n_points} points to {distance_to}"):
            d, _ = ref.distance(mesh.points, signed=signed)
        mesh.point_data["distance"] = np.asarray(d, np.float64)
        array = "distance"
    f = require_point_array(mesh, array, input)
    from cardiomesh_cli.budget import TETS_PER_VOLUME, check_budget
    from cardiomesh_cli.kernels.topology import tet_volumes
    from cardiomesh_cli.algorithms.mesh_refinement import refinement_size

    # a tetrahedron larger than the target h at a vertex becomes ~ 6√2 V / h³ tetrahedra
    h = refinement_size(f, alpha, beta, minimum)
    h_cell = h[mesh.cells].min(axis=1)
    est = float(np.sum(np.maximum(1.0, TETS_PER_VOLUME * np.abs(tet_volumes(mesh.points, mesh.cells)) / h_cell ** 3)))
    check_budget(est, max_elements, f"refining to h = max({minimum:g}, {alpha:g} f^{beta:g})", input)
    with console.step(f"refining {mesh.n_cells} tetrahedra"), reporting(input, minimum="--min"):
        out, report = refine_volume(mesh, array, alpha, beta, minimum, hausd, hgrad)
    if report["tetrahedra_to_refine"] == 0:
        console.info("no tetrahedron is larger than the target size: the mesh is unchanged")
    else:
        console.info(f"{report['tetrahedra_to_refine']} of {report['tetrahedra_in']} tetrahedra refined, "
                     f"{report['kept_unchanged']} kept unchanged: {report['tetrahedra_out']} tetrahedra")
    save(out, output, inputs=[input], force=force, tags_array=tags_array,
         extra={"refine": report})


plugin = Plugin(path="refine", summary="Local refinement of a tetrahedral mesh by h = max(m, α f^β) (MMG3D).",
                command=command, function=refine_volume,
                requires={"input": ('volume', 'finite', 'no_inverted', 'no_degenerate')}, guarantees={"output": VOLUME_GUARANTEES})
