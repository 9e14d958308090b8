"""cardiomesh tethex: tetrahedral mesh → hexahedral mesh (paper §2.4.3)."""

from __future__ import annotations

from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.budget import DEFAULT_MAX_ELEMENTS, MaxElements
from cardiomesh_cli.options import Force, InputFile, Output, TagsArray


def tethex_mesh(mesh, rbs: int = 0):
    """Each tetrahedron → 4 hexahedra and each boundary triangle → 3 quads, then
    ``rbs`` refine-by-splitting passes (hex → 8, quad → 4).  Tags are kept."""
    from cardiomesh_cli.algorithms.tet_hex import tethex

    return tethex(mesh, rbs)


def command(
    input: InputFile,
    output: Output,
    rbs: Annotated[int, typer.Option("--rbs", min=0, max=6, help="Refine-by-splitting passes after the split: each pass splits every hexahedron into 8 and every quad into 4, halving the mesh size (element count × 8 per pass).")] = 0,
    max_elements: MaxElements = DEFAULT_MAX_ELEMENTS,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Convert a tetrahedral mesh into a hexahedral one (tet-hex, paper §2.4.3).

    Every tetrahedron is split into 4 hexahedra through its edge midpoints, face
    centroids and barycentre; every boundary triangle into 3 quads the same way,
    so the quads are exactly faces of the hexahedra.  Each --rbs pass then
    splits every hexahedron into 8 and every quad into 4.  Shared edges and faces
    give one new point, so the result is conforming; volume and surface tags are
    copied to the children, point arrays are interpolated linearly.  The output
    is checked (positive scaled Jacobian at all 8 corners of every hexahedron,
    conforming, every quad a hexahedron face) before it is written.
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.errors import InputError, OutputRefused
    from cardiomesh_cli.options import load_volume, reporting, save
    from cardiomesh_cli.validate import VOLUME_OUTPUT_REQUIREMENTS
    from cardiomesh_cli.algorithms.tet_hex.passes import hex_topology_problems
    from cardiomesh_cli.algorithms.tet_hex import tethex

    mesh = load_volume(input, tags_array)
    if mesh.cell_type != "tetra" and rbs == 0:
        raise InputError("is already hexahedral; give --rbs N to refine it", input)
    from cardiomesh_cli.budget import check_budget

    # exact, not estimated: 4 hexahedra per tetrahedron, 8 children per pass
    check_budget(float(mesh.n_cells) * (4 if mesh.cell_type == "tetra" else 1) * 8.0 ** rbs, max_elements,
                 f"tet-hex with --rbs {rbs}", input)
    require = list(VOLUME_OUTPUT_REQUIREMENTS)
    with console.step(f"tet-hex of {mesh.n_cells} {mesh.cell_type} cells, {rbs} RBS passes"), reporting(input):
        if mesh.cell_type == "tetra":
            # all passes at once from the subdivision template of one tetrahedron; split()
            # checks the template (conforming, quads = hexahedron faces, positive corners)
            # and that every tetrahedron's points sit where its affine map puts them
            out, topo = tethex(mesh, rbs), None
        else:
            out, topo = tethex(mesh, rbs, return_topology=True)
    if topo is not None:
        with console.step("checking the hexahedral mesh"):
            # conforming, every quad a hex face: after RBS exactly in O(n) against the
            # edges and faces carried through the passes (instead of sorting the faces)
            probs = hex_topology_problems(out, topo)
            del topo  # the carried ids (≈ as big as the hexahedra) are not needed for writing
            if probs:
                raise OutputRefused(f"result not written: {probs[0]}", output)
        require.remove("conforming")
    elif out.n_cells > GENERIC_CHECK_LIMIT:
        # a child's corner Jacobians are the template's times its tetrahedron's affine
        # determinant (checked positive): conforming and positive by the checks above
        require = [r for r in require if r not in ("no_inverted", "no_degenerate", "conforming")]
        console.info(f"{out.n_cells} hexahedra checked through the template: conforming, every corner "
                     "Jacobian positive (the generic check is skipped above "
                     f"{GENERIC_CHECK_LIMIT // 1_000_000}M hexahedra)")
    console.info(f"{out.n_cells} hexahedra, {out.n_faces} boundary quads, {out.n_points} points")
    save(out, output, inputs=[input], force=force, tags_array=tags_array, require=require)


#: above this many hexahedra the output of a tetrahedral input is not re-checked by
#: the generic (sorting) checks: split() proves it from its template instead
GENERIC_CHECK_LIMIT = 1_000_000


plugin = Plugin(path="tethex", summary="Tetrahedra → hexahedra (4 per tet) with optional refine-by-splitting.",
                command=command, function=tethex_mesh,  # output checks depend on the size (in the body)
                requires={"input": ('volume', 'finite', 'no_inverted', 'no_degenerate', 'conforming')})
