"""The in-memory mesh model: small, explicit structures of numpy arrays.

A :class:`Surface` is points (n×3 float64), triangles (m×3 int64), per-point and
per-cell arrays and integer cell tags.  A :class:`VolumeMesh` is points, volume
cells (tetrahedra or hexahedra) with volume tags, and its boundary faces
(triangles or quads) with surface tags.  Conversions to other libraries happen at
the edges (``cardiomesh_cli.io``, ``to_pyvista``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

DEFAULT_TAGS_ARRAY = "CellEntityIds"

VOLUME_CELL_TYPES = {"tetra": 4, "hexahedron": 8}
FACE_CELL_TYPES = {"triangle": 3, "quad": 4}


def _as_points(points) -> np.ndarray:
    import numpy as np
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        pts = pts.reshape(-1, 3)
    return pts


def _as_cells(cells, width: int) -> np.ndarray:
    import numpy as np
    c = np.ascontiguousarray(cells, dtype=np.int64)
    return c.reshape(-1, width)


class _Extent:
    """Bounding box helpers shared by both mesh kinds (need ``points``)."""

    points: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    def bounds(self) -> np.ndarray:
        import numpy as np
        if self.n_points == 0:
            return np.zeros((2, 3))
        # by columns: a reduction over the rows of an (n, 3) array is ~6x slower (same values)
        P = self.points
        with np.errstate(invalid="ignore"):
            return np.array([[np.nanmin(P[:, k]) for k in range(P.shape[1])],
                             [np.nanmax(P[:, k]) for k in range(P.shape[1])]])

    def diagonal(self) -> float:
        import numpy as np
        b = self.bounds()
        return float(np.linalg.norm(b[1] - b[0]))


@dataclass
class Surface(_Extent):
    """A triangle surface."""

    points: np.ndarray
    triangles: np.ndarray
    tags: np.ndarray | None = None
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    field_data: dict[str, Any] = field(default_factory=dict)
    tags_source: str | None = None

    def __post_init__(self):
        import numpy as np
        self.points = _as_points(self.points)
        self.triangles = _as_cells(self.triangles, 3)
        if self.tags is not None:
            self.tags = np.ascontiguousarray(self.tags, dtype=np.int32).reshape(-1)

    kind = "surface"

    @property
    def n_cells(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def has_tags(self) -> bool:
        return self.tags is not None

    def tag_values(self) -> np.ndarray:
        import numpy as np

        from .kernels.topology import unique_sorted
        return unique_sorted(self.tags) if self.tags is not None else np.zeros(0, np.int32)

    def copy(self) -> "Surface":
        return Surface(
            self.points.copy(),
            self.triangles.copy(),
            None if self.tags is None else self.tags.copy(),
            {k: v.copy() for k, v in self.point_data.items()},
            {k: v.copy() for k, v in self.cell_data.items()},
            dict(self.field_data),
            self.tags_source,
        )

    def with_tags_or(self, default: int) -> np.ndarray:
        """The tags, or a constant default when the surface has none."""
        import numpy as np
        if self.tags is not None:
            return self.tags
        return np.full(self.n_cells, default, np.int32)

    def select_cells(self, mask: np.ndarray, compact: bool = True) -> "Surface":
        """The sub-surface of the cells where ``mask`` is true (points compacted)."""
        import numpy as np
        mask = np.asarray(mask)
        if mask.dtype != bool:
            keep = np.zeros(self.n_cells, bool)
            keep[mask] = True
            mask = keep
        tris = self.triangles[mask]
        cell_data = {k: v[mask] for k, v in self.cell_data.items()}
        tags = None if self.tags is None else self.tags[mask]
        if not compact:
            return Surface(self.points, tris, tags, dict(self.point_data), cell_data,
                           dict(self.field_data), self.tags_source)
        from .kernels.topology import unique_sorted

        used = unique_sorted(tris)
        remap = np.full(self.n_points, -1, np.int64)
        remap[used] = np.arange(used.size)
        point_data = {k: v[used] for k, v in self.point_data.items()}
        out = Surface(self.points[used], remap[tris], tags, point_data, cell_data,
                      dict(self.field_data), self.tags_source)
        out.field_data["_original_point_ids"] = used
        return out



@dataclass
class VolumeMesh(_Extent):
    """A volume mesh: tetrahedra or hexahedra plus tagged boundary faces."""

    points: np.ndarray
    cells: np.ndarray
    cell_type: str = "tetra"
    volume_tags: np.ndarray | None = None
    faces: np.ndarray | None = None
    face_tags: np.ndarray | None = None
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)
    face_data: dict[str, np.ndarray] = field(default_factory=dict)
    field_data: dict[str, Any] = field(default_factory=dict)
    tags_source: str | None = None

    kind = "volume"

    def __post_init__(self):
        import numpy as np
        self.points = _as_points(self.points)
        if self.cell_type not in VOLUME_CELL_TYPES:
            raise ValueError(f"unknown volume cell type {self.cell_type}")
        self.cells = _as_cells(self.cells, VOLUME_CELL_TYPES[self.cell_type])
        width = 3 if self.cell_type == "tetra" else 4
        if self.faces is None:
            self.faces = np.zeros((0, width), np.int64)
        self.faces = _as_cells(self.faces, width)
        if self.volume_tags is not None:
            self.volume_tags = np.ascontiguousarray(self.volume_tags, np.int32).reshape(-1)
        if self.face_tags is not None:
            self.face_tags = np.ascontiguousarray(self.face_tags, np.int32).reshape(-1)

    @property
    def face_type(self) -> str:
        return "triangle" if self.cell_type == "tetra" else "quad"

    @property
    def n_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def has_tags(self) -> bool:
        return self.volume_tags is not None or self.face_tags is not None

    def copy(self) -> "VolumeMesh":
        return VolumeMesh(
            self.points.copy(), self.cells.copy(), self.cell_type,
            None if self.volume_tags is None else self.volume_tags.copy(),
            self.faces.copy(),
            None if self.face_tags is None else self.face_tags.copy(),
            {k: v.copy() for k, v in self.point_data.items()},
            {k: v.copy() for k, v in self.cell_data.items()},
            {k: v.copy() for k, v in self.face_data.items()},
            dict(self.field_data), self.tags_source,
        )

    def boundary_surface(self) -> Surface:
        """The boundary faces as a surface (tetra meshes only), sharing point ids."""
        if self.cell_type != "tetra":
            raise ValueError("boundary_surface needs a tetrahedral mesh")
        return Surface(self.points, self.faces, self.face_tags,
                       dict(self.point_data), dict(self.face_data))



Mesh = Surface | VolumeMesh


def to_pyvista(mesh: Mesh, tags_name: str = DEFAULT_TAGS_ARRAY):
    """Convert to a pyvista dataset (PolyData for surfaces, UnstructuredGrid for volumes)."""
    import numpy as np
    import pyvista as pv

    if isinstance(mesh, Surface):
        faces = np.hstack([np.full((mesh.n_cells, 1), 3, np.int64), mesh.triangles]).ravel()
        poly = pv.PolyData(mesh.points.copy(), faces)
        for k, v in mesh.point_data.items():
            poly.point_data[k] = v
        for k, v in mesh.cell_data.items():
            poly.cell_data[k] = v
        if mesh.tags is not None:
            poly.cell_data[tags_name] = mesh.tags
        return poly
    import vtk

    vtype = vtk.VTK_TETRA if mesh.cell_type == "tetra" else vtk.VTK_HEXAHEDRON
    ftype = vtk.VTK_TRIANGLE if mesh.face_type == "triangle" else vtk.VTK_QUAD
    w, fw = mesh.cells.shape[1], mesh.faces.shape[1]
    cells = np.concatenate([
        np.hstack([np.full((mesh.n_cells, 1), w), mesh.cells]).ravel(),
        np.hstack([np.full((mesh.n_faces, 1), fw), mesh.faces]).ravel(),
    ]).astype(np.int64)
    types = np.concatenate([np.full(mesh.n_cells, vtype), np.full(mesh.n_faces, ftype)]).astype(np.uint8)
    grid = pv.UnstructuredGrid(cells, types, mesh.points.copy())
    for k, v in mesh.point_data.items():
        grid.point_data[k] = v
    if mesh.volume_tags is not None or mesh.face_tags is not None:
        vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(mesh.n_cells, np.int32)
        ft = mesh.face_tags if mesh.face_tags is not None else np.zeros(mesh.n_faces, np.int32)
        grid.cell_data[tags_name] = np.concatenate([vt, ft]).astype(np.int32)
    return grid
