"""What a distance is measured to (``--distance-to``): a triangle surface or the
segments of a line file, loaded with the commands' checks."""

from __future__ import annotations

from pathlib import Path
from .errors import InputError
from .kernels.distance import point_polyline_distance, point_surface_distance
from .kernels.polylines import read_polylines



class Reference:
    """What a distance is measured to: a triangle surface or a set of segments."""

    def __init__(self, path, surface=None, points=None, segments=None):
        self.path = Path(path)
        self.surface = surface
        self.points = points
        self.segments = segments

    @property
    def kind(self) -> str:
        return "surface" if self.surface is not None else "polyline"

    def distance(self, query, signed: bool = False):
        """(d, closest) from each query point."""
        if self.surface is not None:
            d, c, _ = point_surface_distance(query, self.surface.points, self.surface.triangles, signed=signed)
            return d, c
        if signed:
            raise InputError("--signed needs a reference surface; a polyline has no inside", self.path)
        return point_polyline_distance(query, self.points, self.segments)


def _vtk_counts(path: Path) -> tuple[int, int]:
    from .io.vtkio import _reader_for, _silence_vtk

    vtk = _silence_vtk()
    reader = _reader_for(path, vtk)
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if data is None or not data.IsA("vtkPolyData"):
        return -1, -1
    return data.GetNumberOfPolys() + data.GetNumberOfStrips(), data.GetNumberOfLines()


def load_reference(path, tags_array: str | None = None, signed: bool = False) -> Reference:
    """A reference for distances: a surface file, or a line file (VTP/VTK lines,
    CSV of ordered points)."""
    from .io import memory_entry
    from .options import load_surface

    path = Path(path)
    reqs = ("finite", "no_degenerate", "oriented") if signed else ("finite",)
    if memory_entry(path) is not None:  # a mesh made by an earlier pipeline step
        return Reference(path, surface=load_surface(path, tags_array, require=reqs))
    if not path.exists():
        raise InputError("no such file", path)
    ext = path.suffix.lower()
    if ext in (".csv", ".txt", ".xyz"):
        pts, segs, _ = read_polylines(path)
        return Reference(path, points=pts, segments=segs)
    if ext in (".vtp", ".vtk"):
        npoly, nline = _vtk_counts(path)
        if npoly == 0 and nline > 0:
            pts, segs, _ = read_polylines(path)
            return Reference(path, points=pts, segments=segs)
    s = load_surface(path, tags_array, require=reqs)
    return Reference(path, surface=s)
