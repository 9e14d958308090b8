"""Line files (VTP/VTK lines or polylines, or a CSV of ordered points) as used for rings."""

from __future__ import annotations

from pathlib import Path
import numpy as np
from ..errors import InputError


def read_polylines(path: str | Path):
    """Read a line file: ``(points (n,3), segments (k,2), cell_data {name: (k,)})``.

    VTP/VTK with line or polyline cells (polylines are split into segments; their
    cell arrays repeated per segment), or a CSV/TXT of ordered X,Y,Z rows (one
    open polyline)."""
    path = Path(path)
    if not path.exists():
        raise InputError("no such file", path)
    ext = path.suffix.lower()
    if ext in (".csv", ".txt", ".xyz"):
        pts = read_points_csv(path)
        i = np.arange(len(pts) - 1)
        return pts, np.stack([i, i + 1], 1), {}
    if ext not in (".vtp", ".vtk"):
        raise InputError(f"unsupported line file {ext or '(no extension)'} (use .vtp, .vtk or .csv)", path)
    from ..io.vtkio import _reader_for, _silence_vtk
    from vtkmodules.util.numpy_support import vtk_to_numpy  # not vtk.util: ``import vtk`` loads every module

    vtk = _silence_vtk()
    reader = _reader_for(path, vtk)
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if data is None or not data.IsA("vtkPolyData") or data.GetNumberOfPoints() == 0:
        raise InputError("unreadable or empty line file", path)
    pts = np.array(vtk_to_numpy(data.GetPoints().GetData()), np.float64)
    lines = data.GetLines()
    if lines.GetNumberOfCells() == 0:
        raise InputError("has no line cells", path, hint="give a polyline file such as the output of 'cardiomesh rings'")
    offsets = np.array(vtk_to_numpy(lines.GetOffsetsArray()), np.int64)
    conn = np.array(vtk_to_numpy(lines.GetConnectivityArray()), np.int64)
    if conn.size and (conn.min() < 0 or conn.max() >= len(pts)):
        raise InputError("line connectivity index out of range", path)
    sizes = np.diff(offsets)
    nseg = np.maximum(sizes - 1, 0)
    starts = np.repeat(offsets[:-1], nseg) + (np.arange(nseg.sum()) - np.repeat(np.cumsum(nseg) - nseg, nseg))
    segs = np.stack([conn[starts], conn[starts + 1]], 1)
    n_verts = data.GetVerts().GetNumberOfCells()
    cell_data = {}
    cd = data.GetCellData()
    n_cells_lines = lines.GetNumberOfCells()
    for i in range(cd.GetNumberOfArrays()):
        arr = cd.GetAbstractArray(i)
        if arr is None:
            continue
        if arr.IsA("vtkStringArray"):
            a = np.array([arr.GetValue(j) for j in range(arr.GetNumberOfValues())], dtype=object)
        elif arr.IsA("vtkDataArray"):
            a = np.array(vtk_to_numpy(arr))
        else:
            continue
        if a.shape[0] != data.GetNumberOfCells():
            continue
        a = a[n_verts:n_verts + n_cells_lines]  # VTK orders cells verts, lines, polys
        cell_data[arr.GetName() or f"array{i}"] = np.repeat(a, nseg, axis=0)
    if not np.all(np.isfinite(pts)):
        raise InputError("non-finite coordinates", path)
    return pts, segs, cell_data


def read_points_csv(path: str | Path) -> np.ndarray:
    """Ordered X,Y,Z rows (comma, semicolon or whitespace separated; a header line is skipped)."""
    path = Path(path)
    rows = []
    for ln, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(";", ",").replace("\t", ",").replace(" ", ",").split(",")
        parts = [p for p in parts if p]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows:
                continue  # header
            raise InputError(f"line {ln}: {line[:40]!r} is not X,Y,Z", path) from None
        if len(vals) != 3:
            raise InputError(f"line {ln}: expected 3 coordinates, got {len(vals)}", path)
        rows.append(vals)
    if len(rows) < 2:
        raise InputError("needs at least 2 points", path)
    pts = np.array(rows, np.float64)
    if not np.all(np.isfinite(pts)):
        raise InputError("non-finite coordinates", path)
    return pts


def write_polylines(path: str | Path, loops: list[np.ndarray], cell_arrays: dict[str, list] | None = None,
                    closed=True, provenance: str | None = None) -> Path:
    """Write each (n_i, 3) point list as one polyline cell (closed — one flag or
    one per loop — repeats the first point at the end), with per-loop cell arrays
    (ints, floats or strings)."""
    from ..io import atomic_write
    from ..io.vtkio import _silence_vtk
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray  # not vtk.util: ``import vtk`` loads every module (1 s)

    path = Path(path)
    if path.suffix.lower() != ".vtp":
        raise InputError("line output must be .vtp", path)
    vtk = _silence_vtk()
    pts = np.concatenate([np.asarray(p, np.float64).reshape(-1, 3) for p in loops]) if loops else np.zeros((0, 3))
    sizes = np.array([len(p) for p in loops], np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if loops else np.zeros(0, np.int64)
    closed_each = [bool(closed)] * len(loops) if isinstance(closed, (bool, np.bool_)) else [bool(c) for c in closed]
    conn = []
    for s0, m, cl in zip(starts, sizes, closed_each):
        ids = np.arange(s0, s0 + m)
        conn.append(np.append(ids, s0) if cl else ids)
    conn = np.concatenate(conn).astype(np.int64) if conn else np.zeros(0, np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes + np.array(closed_each, np.int64))]).astype(np.int64)
    data = vtk.vtkPolyData()
    vp = vtk.vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(pts), deep=True))
    data.SetPoints(vp)
    ca = vtk.vtkCellArray()
    ca.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(conn, deep=True))
    data.SetLines(ca)
    for name, vals in (cell_arrays or {}).items():
        if len(vals) and isinstance(vals[0], str):
            sa = vtk.vtkStringArray()
            sa.SetName(name)
            for v in vals:
                sa.InsertNextValue(v)
            data.GetCellData().AddArray(sa)
        else:
            va = numpy_to_vtk(np.ascontiguousarray(np.asarray(vals)), deep=True)
            va.SetName(name)
            data.GetCellData().AddArray(va)
    if provenance:
        sa = vtk.vtkStringArray()
        sa.SetName("cardiomesh_provenance")
        sa.InsertNextValue(provenance)
        data.GetFieldData().AddArray(sa)

    def _w(tmp):
        w = vtk.vtkXMLPolyDataWriter()
        w.SetFileName(str(tmp))
        w.SetInputData(data)
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        if not w.Write():
            raise InputError("VTK could not write the file", path)

    atomic_write(path, _w)
    return path


# ----------------------------------------------------------------- references
