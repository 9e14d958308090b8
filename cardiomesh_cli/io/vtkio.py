"""VTK XML (VTP, VTU) and legacy VTK through VTK's own readers and writers.

Read into a ``meshio.Mesh`` (the neutral exchange structure of ``cardiomesh_cli.io``)
without running any VTK filter, so index ranges can be checked before VTK ever
touches the connectivity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..kernels.topology import unique_sorted

# VTK cell type ids -> meshio names
VTK_TO_MESHIO = {1: "vertex", 3: "line", 5: "triangle", 9: "quad", 10: "tetra", 12: "hexahedron",
                 13: "wedge", 14: "pyramid", 7: "polygon", 4: "polyline", 6: "triangle_strip"}
MESHIO_TO_VTK = {"vertex": 1, "line": 3, "triangle": 5, "quad": 9, "tetra": 10, "hexahedron": 12}


class _ErrorCatcher:
    def __init__(self):
        self.messages: list[str] = []

    def __call__(self, obj, event, calldata=None):
        self.messages.append(str(calldata) if calldata is not None else event)


class _VTK:
    """Only the VTK modules I/O needs (``import vtk`` loads every module: ~3× slower);
    names are looked up on first use."""

    def __init__(self):
        from vtkmodules import vtkCommonCore, vtkCommonDataModel, vtkIOLegacy, vtkIOXML

        self._modules = (vtkCommonCore, vtkCommonDataModel, vtkIOLegacy, vtkIOXML)

    def __getattr__(self, name):
        for mod in self.__dict__["_modules"]:
            if hasattr(mod, name):
                value = getattr(mod, name)
                setattr(self, name, value)
                return value
        raise AttributeError(name)


_vtk_cache: list = []


def _silence_vtk():
    if not _vtk_cache:
        v = _VTK()
        v.vtkObject.GlobalWarningDisplayOff()
        _vtk_cache.append(v)
    return _vtk_cache[0]


def _reader_for(path: Path, vtk):
    ext = path.suffix.lower()
    if ext == ".vtp":
        return vtk.vtkXMLPolyDataReader()
    if ext == ".vtu":
        return vtk.vtkXMLUnstructuredGridReader()
    if ext == ".vtk":
        r = vtk.vtkGenericDataObjectReader()
        r.ReadAllScalarsOn()
        r.ReadAllVectorsOn()
        r.ReadAllFieldsOn()
        return r
    raise InputError(f"not a VTK file extension: {ext}", path)


def _arrays(data, n) -> dict[str, np.ndarray]:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    out = {}
    for i in range(data.GetNumberOfArrays()):
        arr = data.GetAbstractArray(i)
        name = arr.GetName() or f"array{i}"
        if arr.IsA("vtkDataArray"):
            a = vtk_to_numpy(arr)
            if a.shape[0] == n:
                out[name] = np.array(a)
    return out


#: field arrays holding UTF-8 text as unsigned bytes (meshio reads no VTK string arrays)
from .vtkxml import TEXT_FIELDS  # noqa: E402  (field-data arrays that hold text)


def _field_data(data) -> dict:
    """Field data: text (provenance: bytes, or a string array in older files) as str,
    small numeric arrays (tag names ``[tag, dim]``) as numpy."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    out = {}
    fd = data.GetFieldData()
    if fd is None:
        return out
    for i in range(fd.GetNumberOfArrays()):
        arr = fd.GetAbstractArray(i)
        name = arr.GetName() or f"field{i}"
        if arr.IsA("vtkStringArray") and arr.GetNumberOfValues() > 0:
            out[name] = arr.GetValue(0)
        elif arr.IsA("vtkDataArray"):
            a = np.array(vtk_to_numpy(arr))
            if name in TEXT_FIELDS and a.dtype.kind in "iu" and a.size and a.min() >= 0 and a.max() < 256:
                out[name] = a.astype(np.uint8).tobytes().decode("utf-8", "replace")
            elif a.size <= 16:
                out[name] = a.ravel()
    return out


def _cell_array_blocks(cellarray):
    """(sizes, connectivity) of a vtkCellArray as numpy."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    offsets = np.array(vtk_to_numpy(cellarray.GetOffsetsArray()), dtype=np.int64)
    conn = np.array(vtk_to_numpy(cellarray.GetConnectivityArray()), dtype=np.int64)
    return offsets, conn


def _cell_types(grid):
    # VTK 9.6 renamed GetCellTypesArray to GetCellTypes (which returns the array)
    getter = getattr(grid, "GetCellTypes", None)
    arr = getter() if getter is not None else None
    if arr is None or not hasattr(arr, "GetNumberOfTuples"):
        arr = grid.GetCellTypesArray()
    return arr


def read_vtk(path: Path, shown: Path | None = None):
    """Read VTP/VTU/legacy VTK into a meshio.Mesh (a :class:`.vtkxml.LiteMesh` with the
    same attributes when the numpy reader handles the file: no VTK, no meshio loaded)."""
    shown = shown or path
    if path.suffix.lower() in (".vtp", ".vtu") or shown.suffix.lower() in (".vtp", ".vtu"):
        from . import vtkxml

        lite = vtkxml.read(path)
        if lite is not None:
            return lite
    import meshio

    vtk = _silence_vtk()
    from vtkmodules.util.numpy_support import vtk_to_numpy

    reader = _reader_for(shown if path.suffix.lower() not in (".vtp", ".vtu", ".vtk") else path, vtk)
    catcher = _ErrorCatcher()
    reader.AddObserver("ErrorEvent", catcher)
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if data is None:
        raise InputError("unreadable: VTK returned no dataset" + (f" ({catcher.messages[0][:120]})" if catcher.messages else ""), shown)
    if not (data.IsA("vtkPolyData") or data.IsA("vtkUnstructuredGrid")):
        raise InputError(f"unsupported VTK dataset type {data.GetClassName()} (need polydata or an unstructured grid)", shown)
    n_points = data.GetNumberOfPoints()
    n_cells = data.GetNumberOfCells()
    if catcher.messages and (n_points == 0 or n_cells == 0):
        msg = catcher.messages[0].strip().splitlines()
        detail = msg[-1][:160] if msg else ""
        raise InputError(f"unreadable or truncated file ({'VTK: ' + detail if detail else 'VTK read error'})", shown)
    points = np.array(vtk_to_numpy(data.GetPoints().GetData()), dtype=np.float64) if n_points else np.zeros((0, 3))
    if catcher.messages and np.all(np.isfinite(points)):
        msg = catcher.messages[0].strip().splitlines()
        raise InputError(f"read error ({'VTK: ' + msg[-1][:160] if msg else 'VTK read error'})", shown)
    blocks: list[tuple[str, np.ndarray, np.ndarray]] = []  # (type, conn, original cell ids)
    if data.IsA("vtkPolyData"):
        start = 0
        for kind, ca in (("vertex", data.GetVerts()), ("line", data.GetLines()),
                         ("polygon", data.GetPolys()), ("triangle_strip", data.GetStrips())):
            ncell = ca.GetNumberOfCells()
            if ncell == 0:
                continue
            offsets, conn = _cell_array_blocks(ca)
            sizes = np.diff(offsets)
            ids = np.arange(start, start + ncell)
            start += ncell
            if kind == "polygon":
                for size, name in ((3, "triangle"), (4, "quad")):
                    sel = sizes == size
                    if sel.any():
                        idx = offsets[:-1][sel, None] + np.arange(size)
                        blocks.append((name, conn[idx], ids[sel]))
                other = ~np.isin(sizes, (3, 4))
                if other.any():
                    blocks.append(("polygon", np.zeros((int(other.sum()), 0), np.int64), ids[other]))
            elif kind == "line":
                sel = sizes == 2
                if sel.any():
                    idx = offsets[:-1][sel, None] + np.arange(2)
                    blocks.append(("line", conn[idx], ids[sel]))
                if (~sel).any():
                    blocks.append(("polyline", np.zeros((int((~sel).sum()), 0), np.int64), ids[~sel]))
            else:
                blocks.append((kind, np.zeros((ncell, 0), np.int64), ids))
    else:
        types = np.array(vtk_to_numpy(_cell_types(data)), dtype=np.int64) if n_cells else np.zeros(0, np.int64)
        offsets, conn = _cell_array_blocks(data.GetCells()) if n_cells else (np.zeros(1, np.int64), np.zeros(0, np.int64))
        sizes = np.diff(offsets)
        for t in unique_sorted(types):
            sel = np.flatnonzero(types == t)
            name = VTK_TO_MESHIO.get(int(t), f"vtk_type_{int(t)}")
            width = {"vertex": 1, "line": 2, "triangle": 3, "quad": 4, "tetra": 4, "hexahedron": 8,
                     "wedge": 6, "pyramid": 5}.get(name)
            if width is None or np.any(sizes[sel] != width):
                blocks.append((name, np.zeros((sel.size, 0), np.int64), sel))
                continue
            idx = offsets[:-1][sel, None] + np.arange(width)
            blocks.append((name, conn[idx], sel))
    blocks = _known_blocks(blocks, shown)
    point_data = _arrays(data.GetPointData(), n_points)
    cell_arrays = _arrays(data.GetCellData(), n_cells)
    # meshio wants one cell-data list entry per block, in the block order
    cells = [meshio.CellBlock(t, c) for t, c, _ in blocks]
    cell_data = {name: [arr[ids] for _, _, ids in blocks] for name, arr in cell_arrays.items()}
    mesh = meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)
    mesh.field_data = _field_data(data)
    return mesh


def _known_blocks(blocks, shown):
    """Refuse a file of lines only (what ``cardiomesh rings`` writes) and cell types meshio
    has no name for (triangle strips, VTK types without a meshio name), naming the file;
    polylines beside surface cells are ignored like lines are."""
    from meshio._mesh import topological_dimension

    kinds = {t for t, _, _ in blocks}
    if kinds and kinds <= {"vertex", "line", "polyline"}:
        n_lines = sum(len(ids) for t, _, ids in blocks if t in ("line", "polyline"))
        what = f"lines ({n_lines} line cells)" if n_lines else "points only"
        raise InputError(f"file holds {what}, not a surface or volume mesh", shown,
                         hint="'distance --to' reads polyline files; other commands need triangles or tetrahedra")
    unknown = sorted(k for k in kinds if k not in topological_dimension and k != "polyline")
    if unknown:
        raise InputError(f"unsupported VTK cell type(s): {', '.join(unknown)}", shown,
                         hint="triangulate the surface first (e.g. ParaView's Triangulate filter)")
    return [b for b in blocks if b[0] != "polyline"]


from .vtkxml import RAW_LIMIT  # noqa: E402  (VTK XML files above it are written uncompressed)


def write_vtk(mesh, path: Path, field_strings: dict[str, str] | None = None) -> None:
    """Write a meshio.Mesh as VTP (triangles/lines only), VTU or legacy VTK.

    ``field_strings`` (provenance) are written as unsigned-byte field arrays of their
    UTF-8 text: meshio 5.3 fails on VTK string arrays (XML: AssertionError in
    ``_parse_raw_binary``; legacy: ``KeyError: 'string'``), VTK and pyvista read
    both.  ``mesh.field_data`` numeric entries (tag names ``[tag, dim]``) are
    written as integer field arrays.  VTP/VTU go through the numpy writer of
    :mod:`.vtkxml` when it can write the mesh (VTK loads only otherwise)."""
    from . import vtkxml

    if vtkxml.writable(mesh, path):
        vtkxml.write(mesh, path, field_strings)
        return
    vtk = _silence_vtk()
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

    ext = path.suffix.lower()
    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(mesh.points, np.float64), deep=False))  # writing only reads it
    blocks = list(mesh.cells)

    n_pts = len(mesh.points)
    raw_bytes = [mesh.points.nbytes]

    def cellarray(conn_blocks):
        n_conn = sum(int(np.asarray(c).size) for c in conn_blocks)
        # 32-bit ids while they fit (VTK stores either): half the memory and file size
        it = np.int32 if max(n_pts, n_conn) < 2 ** 31 - 1 else np.int64
        sizes = np.concatenate([np.full(len(c), c.shape[1], it) for c in conn_blocks]) if conn_blocks else np.zeros(0, it)
        offsets = np.zeros(len(sizes) + 1, it)
        np.cumsum(sizes, out=offsets[1:])
        conn = np.empty(n_conn, it)
        at = 0
        for c in conn_blocks:
            c = np.asarray(c).ravel()
            conn[at:at + len(c)] = c
            at += len(c)
        raw_bytes.append(conn.nbytes + offsets.nbytes)
        ca = vtk.vtkCellArray()
        # shallow: the VTK arrays keep a reference to these fresh buffers,
        # which saves a copy of the connectivity on millions of cells
        if it is np.int64:
            ca.SetData(numpy_to_vtkIdTypeArray(offsets, deep=False), numpy_to_vtkIdTypeArray(conn, deep=False))
        else:
            ca.SetData(numpy_to_vtk(offsets, deep=False), numpy_to_vtk(conn, deep=False))
        return ca

    if ext == ".vtp" or (ext == ".vtk" and all(b.type in ("triangle", "quad", "line", "vertex") for b in blocks)):
        data = vtk.vtkPolyData()
        data.SetPoints(pts)
        order = []
        verts = [i for i, b in enumerate(blocks) if b.type == "vertex"]
        lines = [i for i, b in enumerate(blocks) if b.type == "line"]
        polys = [i for i, b in enumerate(blocks) if b.type in ("triangle", "quad")]
        other = [b.type for b in blocks if b.type not in ("vertex", "line", "triangle", "quad")]
        if other:
            raise InputError(f"VTP holds surfaces only; this mesh has {', '.join(sorted(set(other)))} cells (write .vtu)", path)
        if verts:
            data.SetVerts(cellarray([blocks[i].data for i in verts]))
        if lines:
            data.SetLines(cellarray([blocks[i].data for i in lines]))
        if polys:
            data.SetPolys(cellarray([blocks[i].data for i in polys]))
        order = verts + lines + polys  # VTK orders cells verts, lines, polys
    else:
        data = vtk.vtkUnstructuredGrid()
        data.SetPoints(pts)
        order = list(range(len(blocks)))
        types = np.concatenate([np.full(len(b.data), MESHIO_TO_VTK[b.type], np.uint8) for b in blocks])
        ca = cellarray([blocks[i].data for i in order])
        data.SetCells(numpy_to_vtk(types, deep=True, array_type=vtk.VTK_UNSIGNED_CHAR), ca)
    for name, arr in mesh.point_data.items():
        va = numpy_to_vtk(np.ascontiguousarray(arr), deep=True)
        va.SetName(name)
        data.GetPointData().AddArray(va)
    for name, per_block in mesh.cell_data.items():
        arr = np.concatenate([np.asarray(per_block[i]) for i in order])
        va = numpy_to_vtk(np.ascontiguousarray(arr), deep=True)
        va.SetName(name)
        data.GetCellData().AddArray(va)
    fields = {k: np.asarray(v).ravel() for k, v in (getattr(mesh, "field_data", None) or {}).items()
              if not isinstance(v, str)}
    for name, text in (field_strings or {}).items():
        fields[name] = np.frombuffer(text.encode("utf-8"), np.uint8)
    for name, arr in fields.items():
        va = numpy_to_vtk(np.ascontiguousarray(arr), deep=True)
        va.SetName(name)
        data.GetFieldData().AddArray(va)
    if ext == ".vtp":
        writer = vtk.vtkXMLPolyDataWriter()
    elif ext == ".vtu":
        writer = vtk.vtkXMLUnstructuredGridWriter()
    else:
        writer = vtk.vtkPolyDataWriter() if data.IsA("vtkPolyData") else vtk.vtkUnstructuredGridWriter()
        writer.SetFileTypeToBinary()
        # legacy 4.2: every VTK reader (old ParaView too) and meshio 5.3 read it; meshio's
        # 5.1 reader takes VTK's 'int' for int64 and knows no 'long'/'unsigned_char'
        writer.SetFileVersion(42)
    if ext in (".vtp", ".vtu"):
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        if sum(raw_bytes) <= RAW_LIMIT:
            writer.SetCompressorTypeToZLib()
            # level 1: ~40% faster than the default 5 on millions of cells, files ~4% larger
            writer.SetCompressionLevel(1)
        else:
            # zlib runs at ~100 MB/s on one core: 20 s for a 21M-hexahedron mesh that is
            # written raw in 1 s (readable by every VTK reader and meshio alike)
            writer.SetCompressorTypeToNone()
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    if not writer.Write():
        raise InputError("VTK could not write the file", path)
