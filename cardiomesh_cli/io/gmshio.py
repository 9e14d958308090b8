"""Gmsh MSH 2.2 / 4.1 written through the gmsh API, so every tag becomes its own
physical group (meshio collapses tags per cell block in 4.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import Surface, VolumeMesh
from ..kernels.topology import unique_sorted

GMSH_TYPE = {"triangle": 2, "quad": 3, "tetra": 4, "hexahedron": 5}


def write_msh(mesh: Surface | VolumeMesh, path: Path, version: str = "4.1", with_tags: bool | None = True,
              provenance: str | None = None, names: dict[int, str] | None = None) -> None:
    """``names`` ({tag: name}) become ``$PhysicalNames`` (dimension and tag as written)."""
    import gmsh

    if version not in ("2.2", "4.1"):
        raise InputError(f"unknown Gmsh MSH version {version!r}", hint="use 2.2 or 4.1")
    blocks = []  # (dim, cell type, conn, tags)
    if isinstance(mesh, Surface):
        blocks.append((2, "triangle", mesh.triangles, mesh.tags))
    else:
        blocks.append((3, mesh.cell_type, mesh.cells, mesh.volume_tags))
        if mesh.n_faces:
            blocks.append((2, mesh.face_type, mesh.faces, mesh.face_tags))
    tagged = bool(with_tags) and all(t is not None for _, _, _, t in blocks)
    if tagged:
        allt = np.concatenate([t for *_, t in blocks])
        if allt.size and allt.min() <= 0:
            raise InputError("Gmsh physical groups must be positive integers; the mesh has tag "
                             f"{int(allt.min())}", path, hint="retag, or write .vtu")
    gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("cardiomesh")
        entity = {}
        next_entity = {2: 1, 3: 1}
        for dim, _, conn, tags in blocks:
            values = unique_sorted(tags) if tagged else np.array([0])
            for v in values:
                e = next_entity[dim]
                next_entity[dim] += 1
                gmsh.model.addDiscreteEntity(dim, e)
                entity[(dim, int(v))] = e
        top_dim = blocks[0][0]
        first = entity[(top_dim, int(unique_sorted(blocks[0][3])[0]) if tagged else 0)]
        n = mesh.n_points
        gmsh.model.mesh.addNodes(top_dim, first, np.arange(1, n + 1, dtype=np.uint64),
                                 np.ascontiguousarray(mesh.points, np.float64).ravel())
        next_el = 1
        for dim, ctype, conn, tags in blocks:
            values = unique_sorted(tags) if tagged else np.array([0])
            for v in values:
                sel = conn[tags == v] if tagged else conn
                k = len(sel)
                gmsh.model.mesh.addElementsByType(
                    entity[(dim, int(v))], GMSH_TYPE[ctype],
                    np.arange(next_el, next_el + k, dtype=np.uint64),
                    (np.ascontiguousarray(sel, np.int64) + 1).astype(np.uint64).ravel())
                next_el += k
                if tagged:
                    gmsh.model.addPhysicalGroup(dim, [entity[(dim, int(v))]], int(v),
                                                name=(names or {}).get(int(v), ""))
        gmsh.option.setNumber("Mesh.MshFileVersion", float(version))
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.option.setNumber("Mesh.SaveAll", 0 if tagged else 1)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
