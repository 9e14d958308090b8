"""Tet-hex (Fedele & Quarteroni, Section 2.4.3): tet → 4 hexes, triangle → 3 quads,
then refine-by-splitting passes (hex → 8, quad → 4).

:mod:`.passes` splits pass by pass (and carries the topology for the exact check);
:mod:`.template` makes all passes at once from a checked template."""

from __future__ import annotations

from ...errors import InputError
from ...mesh import VolumeMesh
from .passes import (HexTopology, hex_topology, hex_topology_problems, refine_by_splitting, refine_by_splitting_topo,
                     tet_to_hex)


def tethex(mesh: VolumeMesh, rbs: int = 0, return_topology: bool = False):
    """Tet-hex (paper §2.4.3): tet → 4 hexes, triangle → 3 quads, then ``rbs``
    refine-by-splitting passes (hex → 8, quad → 4).  A tetrahedral input goes
    through :func:`.template.split` (all passes at once, checked
    against its template); a hexahedral input skips the first step and is split
    pass by pass.  With ``return_topology`` the passes are made one by one and the
    unique edges and faces of the result are returned too (for the exact O(n)
    conformity check) — computed by sorting once, then carried through the passes."""
    if rbs < 0:
        raise InputError("rbs must be 0 or more", param="rbs")
    if mesh.cell_type == "tetra" and not return_topology:
        from .template import split

        return split(mesh, rbs)  # all passes at once from the template (checked)
    out = tet_to_hex(mesh) if mesh.cell_type == "tetra" else mesh
    topo = None
    if rbs > 0 or return_topology:
        topo = hex_topology(out.cells, out.faces)
    for k in range(rbs):
        out, topo = refine_by_splitting_topo(out, topo, last=(k == rbs - 1))
    return (out, topo) if return_topology else out


__all__ = ["tethex", "tet_to_hex", "refine_by_splitting", "HexTopology", "hex_topology",
           "refine_by_splitting_topo", "hex_topology_problems"]
