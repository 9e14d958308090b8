"""VTK XML (VTP, VTU) read and written with numpy alone, for the files cardiomesh, VTK,
ParaView, pyvista and meshio write.

Loading VTK's I/O modules costs more than reading or writing a 100k-triangle surface
(``import`` of vtkCommonCore/DataModel/IOXML/IOLegacy ~0.15-0.3 s, meshio ~0.1 s more),
so every small command paid it twice.  This module handles the common cases: one
piece, little-endian, arrays appended (raw or base64: VTK's, ParaView's), inline base64
(``format="binary"``: pyvista's, meshio's; header and data encoded as two streams or
one) or inline text (integers and Float64), uncompressed or ``vtkZLibDataCompressor``,
cells of the fixed-width types cardiomesh uses, some of them surface or volume cells.
Anything else (several pieces, strings, polygons, strips, big-endian, LZ4/LZMA, text
Float32, polyhedra, a truncated, damaged or inconsistent file) makes :func:`read`
return ``None`` and the caller reads it with VTK as before, so error messages and odd
files keep VTK's behaviour.  tests/test_vtkxml_numpy.py compares what it reads with
VTK's reader for every layout VTK's writer makes.

The writer produces what VTK's own XML writer produces for these meshes (appended raw
binary, UInt64 headers, 32-bit connectivity while it fits, zlib in 32 KiB blocks below
``RAW_LIMIT``: level 1 for the arrays that shrink, stored for those that do not): VTK, ParaView, pyvista and meshio read it; the bytes depend on the
mesh only.
"""

from __future__ import annotations

import re
import zlib
from pathlib import Path

import numpy as np
from ..kernels.topology import unique_sorted

_TYPES = {"Float32": np.float32, "Float64": np.float64, "Int8": np.int8, "UInt8": np.uint8,
          "Int16": np.int16, "UInt16": np.uint16, "Int32": np.int32, "UInt32": np.uint32,
          "Int64": np.int64, "UInt64": np.uint64}
_NAMES = {np.dtype(v).newbyteorder("<"): k for k, v in _TYPES.items()}

#: VTK cell type ids of the fixed-width cells read here -> (meshio name, width)
_FIXED = {1: ("vertex", 1), 3: ("line", 2), 5: ("triangle", 3), 9: ("quad", 4), 10: ("tetra", 4),
          12: ("hexahedron", 8), 13: ("wedge", 6), 14: ("pyramid", 5)}
_VTK_ID = {"vertex": 1, "line": 3, "triangle": 5, "quad": 9, "tetra": 10, "hexahedron": 12}

#: uncompressed block size of zlib-compressed arrays (VTK's own default)
BLOCK = 32768
#: points + connectivity above this many bytes are written uncompressed: zlib runs at
#: ~100 MB/s on one core (20 s for a 21M-hexahedron mesh that is written raw in 1 s)
RAW_LIMIT = 64 * 2 ** 20
#: field-data arrays that hold text (uint8 codes): the provenance
TEXT_FIELDS = ("cardiomesh_provenance",)
#: zlib level: 1 is ~40% faster than VTK's default 5 on millions of cells, files ~4% larger
LEVEL = 1
#: an array whose first block compresses to more than this fraction is stored uncompressed:
#: zlib level 1 was ~90% of writing a 100k-triangle VTP (0.1-0.2 s), for 1.85 MB instead of
#: 3.05 MB; coordinates shrink 5%, connectivity 45% (the costly one), offsets 65%, tags 99%
STORE_RATIO = 0.5
#: blocks of one array above which zlib runs on a few threads (zlib releases the GIL):
#: at 1M triangles compressing took 0.21 s and decompressing 0.07 s of a whole command
THREADED_BLOCKS = 16


def _zmap(fn, items: list) -> list:
    """``[fn(x) for x in items]``, on ``CARDIOMESH_THREADS`` (default: the cores) threads
    when there are many items; the results in order, so the bytes do not depend on it."""
    if len(items) < THREADED_BLOCKS:
        return [fn(x) for x in items]
    from ..kernels.parallel import n_workers

    workers = min(n_workers(), 4)
    if workers < 2:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    # a few large chunks per thread (one task per 32 KiB block costs more than it saves)
    step = -(-len(items) // (2 * workers))
    groups = [items[i:i + step] for i in range(0, len(items), step)]
    with ThreadPoolExecutor(workers) as ex:
        return [y for part in ex.map(lambda g: [fn(x) for x in g], groups) for y in part]


class Block:
    """A cell block with meshio's ``type`` / ``data`` attributes (no meshio import)."""

    def __init__(self, type: str, data):
        self.type = type
        self.data = data

    def __len__(self):
        return len(self.data)


class LiteMesh:
    """The attributes of ``meshio.Mesh`` that cardiomesh's readers and writers use."""

    def __init__(self, points, cells, point_data=None, cell_data=None, field_data=None):
        self.points = points
        self.cells = [c if isinstance(c, Block) else Block(*c) for c in cells]
        self.point_data = point_data or {}
        self.cell_data = cell_data or {}
        self.field_data = field_data or {}
        self.cell_sets = {}


CellBlock = Block
Mesh = LiteMesh


class _Unsupported(Exception):
    """Not a file this reader handles: read it with VTK."""


# ---------------------------------------------------------------- reading


def read(path: Path):
    """A :class:`LiteMesh` (as ``vtkio.read_vtk`` would give), or None to read it with VTK."""
    try:
        return _read(Path(path))
    except MemoryError:
        raise
    except Exception:  # unsupported, damaged (XML, base64, zlib, sizes) or unreadable: VTK judges
        return None


def _read(path: Path):
    import xml.etree.ElementTree as ET

    with open(path, "rb") as f:
        data = f.read()
    if b"<VTKFile" not in data[:4096]:
        raise _Unsupported("not VTK XML")
    at = data.find(b"<AppendedData")
    appended = None
    if at >= 0:
        tag_end = data.index(b">", at)
        m = re.search(rb'encoding\s*=\s*"([^"]*)"', data[at:tag_end])
        if not m or m.group(1) not in (b"raw", b"base64"):
            raise _Unsupported("appended encoding")
        start = data.index(b"_", tag_end) + 1
        if m.group(1) == b"raw":
            appended = _Raw(memoryview(data)[start:])
        else:
            end = data.find(b"</AppendedData", start)
            appended = _Base64(bytes(data[start:end if end >= 0 else len(data)]).rstrip())
        root = ET.fromstring(data[:at] + b"</VTKFile>")
    else:
        root = ET.fromstring(data)
    del data
    kind = root.get("type")
    if root.tag != "VTKFile" or kind not in ("PolyData", "UnstructuredGrid"):
        raise _Unsupported(kind)
    if root.get("byte_order", "LittleEndian") != "LittleEndian":
        raise _Unsupported("big-endian")
    if root.get("version") not in ("0.1", "1.0", "2.0", "2.1", "2.2"):
        raise _Unsupported("version")
    header = {"UInt32": np.dtype("<u4"), "UInt64": np.dtype("<u8")}[root.get("header_type", "UInt32")]
    compressor = root.get("compressor")
    if compressor not in (None, "vtkZLibDataCompressor"):
        raise _Unsupported(compressor)
    grid = root.find(kind)
    if grid is None:
        raise _Unsupported("no grid")
    pieces = grid.findall("Piece")
    if len(pieces) != 1:
        raise _Unsupported("pieces")
    piece = pieces[0]

    def array(el, n_tuples=None, to=None):
        """The array of ``el`` (``to``: as that dtype, converted in the one copy made)."""
        if el.tag != "DataArray":
            raise _Unsupported("not a DataArray")
        fmt = el.get("format")
        dtype = np.dtype(_TYPES[el.get("type")]).newbyteorder("<")
        ncomp = int(el.get("NumberOfComponents", "1"))
        if n_tuples is None:
            n_tuples = int(el.get("NumberOfTuples"))
        count = n_tuples * ncomp
        want = count * dtype.itemsize
        if fmt == "appended":
            if appended is None:
                raise _Unsupported("no appended data")
            buf = _payload(appended, int(el.get("offset")), header, compressor is not None, want,
                           remember=isinstance(appended, _Raw))
            a = np.frombuffer(buf, dtype).astype(to or dtype.newbyteorder("="), copy=True)
        elif fmt == "binary":  # inline base64 (pyvista and meshio write these)
            buf = _payload(_Base64(b"".join((el.text or "").encode("ascii").split())), 0, header,
                           compressor is not None, want)
            a = np.frombuffer(buf, dtype).astype(to or dtype.newbyteorder("="), copy=True)
        elif fmt == "ascii" and (dtype.kind in "iu" or dtype == np.dtype("<f8")):
            # integers and Float64 as text (Float32 text: VTK's own parser rounds once)
            words = (el.text or "").split()
            if len(words) != count:
                raise _Unsupported("ascii size")
            a = np.array(words, dtype=dtype.newbyteorder("=")).astype(to or dtype.newbyteorder("="), copy=False)
        else:
            raise _Unsupported("format")
        if a.size != count:
            raise _Unsupported("size")
        return a.reshape(n_tuples, ncomp) if ncomp > 1 else a

    n_points = int(piece.get("NumberOfPoints"))
    field_data = {}
    fd = grid.find("FieldData")
    if fd is not None:

        for el in fd:
            name = el.get("Name")
            a = array(el).ravel()
            if name in TEXT_FIELDS and a.dtype.kind in "iu" and a.size and a.min() >= 0 and a.max() < 256:
                field_data[name] = a.astype(np.uint8).tobytes().decode("utf-8", "replace")
            elif a.size <= 16:
                field_data[name] = a
    pts_el = piece.find("Points")
    if pts_el is None or len(pts_el) != 1 or int(pts_el[0].get("NumberOfComponents", "1")) != 3 or n_points == 0:
        raise _Unsupported("points")  # VTK reports empty/point-less files
    points = array(pts_el[0], n_points, np.float64)
    blocks: list[tuple[str, np.ndarray, np.ndarray]] = []  # (type, conn, original cell ids)
    if kind == "PolyData":
        start_id = 0
        for section, name, width in (("Verts", "vertex", 1), ("Lines", "line", 2), ("Polys", None, None),
                                     ("Strips", "strip", None)):
            count = int(piece.get("NumberOf" + section, "0"))
            el = piece.find(section)
            if count == 0:
                continue
            if name == "strip" or el is None:
                raise _Unsupported("strips")
            arrays = {a.get("Name"): a for a in el}
            offsets = array(arrays["offsets"], count, np.int64)
            conn = array(arrays["connectivity"], int(offsets[-1]), np.int64)
            ids = np.arange(start_id, start_id + count)
            start_id += count
            if name is None and offsets[-1] == 3 * count and np.array_equal(offsets, 3 * (ids - (start_id - count) + 1)):
                # triangles only (every surface cardiomesh reads): the rows as they are
                blocks.append(("triangle", conn.reshape(-1, 3), ids))
                continue
            sizes = np.diff(offsets, prepend=0)
            if sizes.min() < 1:
                raise _Unsupported("sizes")
            if name is None:  # triangles and quads
                if not np.isin(sizes, (3, 4)).all():
                    raise _Unsupported("polygons")
                for size, bname in ((3, "triangle"), (4, "quad")):
                    sel = sizes == size
                    if sel.any():
                        idx = (offsets[sel] - size)[:, None] + np.arange(size)
                        blocks.append((bname, conn[idx], ids[sel]))
            else:
                if np.any(sizes != width):
                    raise _Unsupported("polyline")
                blocks.append((name, conn.reshape(-1, width), ids))
        n_cells = start_id
    else:
        n_cells = int(piece.get("NumberOfCells"))
        el = piece.find("Cells")
        if n_cells == 0 or el is None:
            raise _Unsupported("no cells")
        arrays = {a.get("Name"): a for a in el}
        if set(arrays) != {"connectivity", "offsets", "types"}:
            raise _Unsupported("faces")
        types = array(arrays["types"], n_cells).astype(np.int64)
        offsets = array(arrays["offsets"], n_cells).astype(np.int64)
        conn = array(arrays["connectivity"], int(offsets[-1])).astype(np.int64)
        sizes = np.diff(offsets, prepend=0)
        for t in unique_sorted(types):
            if int(t) not in _FIXED:
                raise _Unsupported("cell type")
            name, width = _FIXED[int(t)]
            sel = np.flatnonzero(types == t)
            if np.any(sizes[sel] != width):
                raise _Unsupported("cell size")
            idx = (offsets[sel] - width)[:, None] + np.arange(width)
            blocks.append((name, conn[idx], sel))

    def data_arrays(section, n):
        out = {}
        el = piece.find(section)
        for i, a in enumerate(el if el is not None else ()):
            arr = array(a, n)
            out[a.get("Name") or f"array{i}"] = arr
        return out

    if {t for t, _, _ in blocks} <= {"vertex", "line"}:
        raise _Unsupported("no surface or volume cells")  # vtkio names the file and what it holds
    point_data = data_arrays("PointData", n_points)
    cell_arrays = data_arrays("CellData", n_cells)
    cells = [Block(t, c) for t, c, _ in blocks]
    if len(blocks) == 1 and len(blocks[0][2]) == n_cells:   # one block of every cell, in order
        cell_data = {name: [arr] for name, arr in cell_arrays.items()}
    else:
        cell_data = {name: [arr[ids] for _, _, ids in blocks] for name, arr in cell_arrays.items()}
    return LiteMesh(points, cells, point_data, cell_data, field_data)


class _Raw:
    """Appended raw binary: bytes at byte offsets."""

    def __init__(self, raw: memoryview):
        self.raw = raw

    def __len__(self):
        return len(self.raw)

    def header(self, offset: int, nbytes: int):
        if offset < 0 or offset + nbytes > len(self.raw):
            raise _Unsupported("truncated")
        return self.raw[offset:offset + nbytes]

    def body(self, offset: int, head_bytes: int, nbytes: int):
        at = offset + head_bytes
        if at + nbytes > len(self.raw):
            raise _Unsupported("truncated")
        return self.raw[at:at + nbytes]


def _b64chars(nbytes: int) -> int:
    return 4 * ((nbytes + 2) // 3)


class _Base64:
    """Base64 text (appended at character offsets, or one inline array at 0).  VTK
    encodes an array's header and its data as two streams (the header's padded), meshio
    as one: both are read, told apart by the header's padding."""

    def __init__(self, text: bytes):
        self.text = text

    def __len__(self):  # a bound on the bytes it holds
        return len(self.text)

    def _decode(self, start: int, nbytes: int) -> bytes:
        import base64
        import binascii

        chunk = self.text[start:start + _b64chars(nbytes)]
        if start < 0 or len(chunk) != _b64chars(nbytes):
            raise _Unsupported("truncated")
        try:
            out = base64.b64decode(chunk, validate=True)
        except binascii.Error:
            raise _Unsupported("base64") from None
        if len(out) < nbytes:
            raise _Unsupported("base64 size")
        return out[:nbytes]

    def header(self, offset: int, nbytes: int):
        return self._decode(offset, nbytes)

    def body(self, offset: int, head_bytes: int, nbytes: int):
        chars = _b64chars(head_bytes)
        if self.text[offset + chars - 1:offset + chars] == b"=" or head_bytes % 3 == 0:
            return self._decode(offset + chars, nbytes)  # two streams (VTK)
        return self._decode(offset, head_bytes + nbytes)[head_bytes:]  # one stream (meshio)


def _payload(src, offset: int, header: np.dtype, compressed: bool, want: int, remember: bool = False) -> bytes:
    """The bytes of one array (exactly ``want`` of them, else unsupported) from ``src``
    (:class:`_Raw` or :class:`_Base64`): a header of ``header`` integers, then the data,
    raw or in zlib blocks (``remember``: kept with their blocks for the writer,
    :func:`_remember`)."""
    h = header.itemsize
    if not compressed:
        n = int(np.frombuffer(src.header(offset, h), header)[0])
        if n != want:
            raise _Unsupported("size")
        return src.body(offset, h, n)
    nblocks = int(np.frombuffer(src.header(offset, h), header)[0])
    if nblocks < 0 or nblocks > len(src) // max(h, 1):
        raise _Unsupported("header")
    head = np.frombuffer(src.header(offset, h * (3 + nblocks)), header).astype(np.int64)
    if len(head) != 3 + nblocks:
        raise _Unsupported("header")
    csizes = head[3:]
    total = int(csizes.sum())
    if total > len(src) or (csizes < 0).any():
        raise _Unsupported("truncated")
    body = src.body(offset, h * (3 + nblocks), total)
    ends = np.cumsum(csizes).tolist()
    view = memoryview(body)
    blocks = [view[a:b] for a, b in zip([0, *ends[:-1]], ends)]
    out = b"".join(_zmap(zlib.decompress, blocks))
    if len(out) != want:
        raise _Unsupported("size")
    if remember and nblocks > 1:
        _remember(out, blocks, int(head[1]))
    return out


# ---------------------------------------------------------------- compressed blocks read, written again

#: arrays read from zlib-compressed appended data: (decoded bytes, compressed blocks, block size)
_READ_BLOCKS: list = []
#: decoded bytes :data:`_READ_BLOCKS` keeps at most (the oldest go first)
READ_BLOCKS_BYTES = 256 << 20


def _remember(decoded: bytes, blocks: list, block: int) -> None:
    """Keep an array's decoded bytes and compressed blocks as read: an output array whose
    32 KiB blocks hold the same bytes (tag simple-array and connectivity write the
    input's points, triangles and point arrays again; connect surfaces the first
    surface's) reuses the compressed blocks instead of compressing them again
    (:meth:`_Appended.add`): at 1M triangles zlib took 0.2-0.5 s of those commands."""
    if block != BLOCK or len(decoded) > READ_BLOCKS_BYTES:
        return
    _READ_BLOCKS.append((decoded, blocks, block))
    total = sum(len(d) for d, _, _ in _READ_BLOCKS)
    while total > READ_BLOCKS_BYTES:
        total -= len(_READ_BLOCKS.pop(0)[0])


def _reused_blocks(body: bytes, level: int, first: bytes | None) -> list:
    """Per 32 KiB block of ``body`` (an array's little-endian bytes): the compressed block
    of an array read earlier whose decoded bytes at the same place are the same, or None
    (compress it).  The bytes written are those the compressor makes: a source is used
    only when its first block is the first block of ``body`` compressed here at
    ``level`` (``first``: that block when the caller has it), i.e. it was written by
    this zlib at this level; every reused block's decoded bytes are compared whole."""
    n = -(-len(body) // BLOCK)
    out = [None] * n
    if n < 2 or not _READ_BLOCKS:
        return out
    head = body[:BLOCK]
    for decoded, blocks, _ in reversed(_READ_BLOCKS):
        if len(decoded) <= BLOCK or decoded[:BLOCK] != head:
            continue
        if first is None:
            first = zlib.compress(head, level)
        if bytes(blocks[0]) != first:
            continue
        for k in range(min(n, len(blocks))):   # loop over blocks (hundreds), not values
            a, b = k * BLOCK, (k + 1) * BLOCK
            if decoded[a:b] == body[a:b]:       # bytes slices: one memcmp (same lengths too)
                out[k] = blocks[k]
        break
    return out


# ---------------------------------------------------------------- writing


def writable(mesh, path: Path) -> bool:
    """True when :func:`write` can write ``mesh`` (else VTK's writer does)."""
    if path.suffix.lower() not in (".vtp", ".vtu"):
        return False
    arrays = [mesh.points, *mesh.point_data.values()]
    arrays += [a for per in mesh.cell_data.values() for a in per]
    arrays += [v for v in (mesh.field_data or {}).values() if not isinstance(v, str)]
    if any(np.asarray(a).dtype.newbyteorder("<") not in _NAMES for a in arrays):
        return False
    if path.suffix.lower() == ".vtp":
        return all(b.type in ("vertex", "line", "triangle", "quad") for b in mesh.cells)
    return all(b.type in _VTK_ID for b in mesh.cells)


def _attr(value: str) -> str:
    return (str(value).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;").replace("\n", "&#10;").replace("\t", "&#9;").replace("\r", "&#13;"))


class _Appended:
    def __init__(self, compress: bool):
        self.compress = compress
        self.chunks: list[bytes] = []
        self.offset = 0

    def add(self, arr: np.ndarray) -> int:
        arr = np.ascontiguousarray(arr)
        body = arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()
        at = self.offset
        if not self.compress:
            parts = [np.array([len(body)], "<u8").tobytes(), body]
        else:
            # zlib level 1 only where it pays (see STORE_RATIO); the others are stored
            # (level 0: a memcpy).  Decided on the first block: the bytes depend on the data only.
            level = LEVEL
            first = None
            if len(body) > BLOCK:
                first = zlib.compress(body[:BLOCK], LEVEL)
                if len(first) > STORE_RATIO * BLOCK:
                    level, first = 0, None
            view = memoryview(body)
            # blocks read earlier with the same bytes are not compressed again (same bytes out)
            reused = _reused_blocks(body, level, first)
            todo = [k for k, r in enumerate(reused) if r is None]
            for k, c in zip(todo, _zmap(lambda b: zlib.compress(b, level), [view[k * BLOCK:(k + 1) * BLOCK] for k in todo])):
                reused[k] = c
            blocks = reused
            last = len(body) % BLOCK
            head = np.array([len(blocks), BLOCK, last, *map(len, blocks)], "<u8")
            parts = [head.tobytes(), *blocks]
        for p in parts:
            self.chunks.append(p)
            self.offset += len(p)
        return at


def write(mesh, path: Path, field_strings: dict[str, str] | None = None) -> None:
    """Write ``mesh`` (meshio-like: points, cells, point_data, cell_data, field_data) as
    VTP or VTU; ``field_strings`` as unsigned-byte field arrays of their UTF-8 text
    (see ``vtkio.write_vtk``)."""
    path = Path(path)
    vtp = path.suffix.lower() == ".vtp"
    points = np.ascontiguousarray(mesh.points, np.float64)
    blocks = list(mesh.cells)
    n_pts = len(points)
    n_conn = sum(int(np.asarray(b.data).size) for b in blocks)
    it = np.int32 if max(n_pts, n_conn) < 2 ** 31 - 1 else np.int64
    raw_bytes = points.nbytes + n_conn * np.dtype(it).itemsize
    app = _Appended(compress=raw_bytes <= RAW_LIMIT)

    def da(arr, name, extra="", ncomp=None):
        arr = np.asarray(arr)
        if ncomp is None:
            ncomp = 1 if arr.ndim == 1 else int(np.prod(arr.shape[1:]))
        comp = f' NumberOfComponents="{ncomp}"' if ncomp != 1 or name == "Points" else ""
        t = _NAMES[arr.dtype.newbyteorder("<")]
        return (f'<DataArray type="{t}" Name="{_attr(name)}"{comp}{extra} format="appended" '
                f'offset="{app.add(arr)}"/>')

    def cellarrays(sel):
        conn_blocks = [np.asarray(blocks[i].data) for i in sel]
        sizes = np.concatenate([np.full(len(c), c.shape[1], it) for c in conn_blocks])
        offsets = np.cumsum(sizes, dtype=it)
        conn = np.concatenate([c.astype(it, copy=False).ravel() for c in conn_blocks])
        return conn, offsets

    order: list[int]
    lines = []  # no XML declaration: VTK writes none either
    kind = "PolyData" if vtp else "UnstructuredGrid"
    lines.append(f'<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" header_type="UInt64"'
                 + (' compressor="vtkZLibDataCompressor"' if app.compress else "") + ">")
    lines.append(f"  <{kind}>")
    fields = {k: np.asarray(v).ravel() for k, v in (getattr(mesh, "field_data", None) or {}).items()
              if not isinstance(v, str)}
    for name, text in (field_strings or {}).items():
        fields[name] = np.frombuffer(text.encode("utf-8"), np.uint8)
    if fields:
        lines.append("    <FieldData>")
        for name, arr in fields.items():
            lines.append("      " + da(arr, name, f' NumberOfTuples="{len(arr)}"', ncomp=1))
        lines.append("    </FieldData>")
    if vtp:
        verts = [i for i, b in enumerate(blocks) if b.type == "vertex"]
        lns = [i for i, b in enumerate(blocks) if b.type == "line"]
        polys = [i for i, b in enumerate(blocks) if b.type in ("triangle", "quad")]
        order = verts + lns + polys  # VTK orders cells verts, lines, polys
        counts = {s: sum(len(blocks[i].data) for i in sel) for s, sel in
                  (("Verts", verts), ("Lines", lns), ("Strips", []), ("Polys", polys))}
        lines.append(f'    <Piece NumberOfPoints="{n_pts}" ' +
                     " ".join(f'NumberOf{s}="{c}"' for s, c in counts.items()) + " >")
    else:
        order = list(range(len(blocks)))
        lines.append(f'    <Piece NumberOfPoints="{n_pts}" NumberOfCells="{sum(len(b.data) for b in blocks)}" >')
    lines.append("      <PointData>")
    for name, arr in mesh.point_data.items():
        lines.append("        " + da(arr, name))
    lines.append("      </PointData>")
    lines.append("      <CellData>")
    for name, per_block in mesh.cell_data.items():
        lines.append("        " + da(np.concatenate([np.asarray(per_block[i]) for i in order]), name))
    lines.append("      </CellData>")
    lines.append("      <Points>")
    lines.append("        " + da(points, "Points", ncomp=3))
    lines.append("      </Points>")
    if vtp:
        for section, sel in (("Verts", verts), ("Lines", lns), ("Polys", polys)):
            if not sel:
                continue
            conn, offsets = cellarrays(sel)
            lines.append(f"      <{section}>")
            lines.append("        " + da(conn, "connectivity"))
            lines.append("        " + da(offsets, "offsets"))
            lines.append(f"      </{section}>")
    elif blocks:
        conn, offsets = cellarrays(order)
        types = np.concatenate([np.full(len(b.data), _VTK_ID[b.type], np.uint8) for b in blocks])
        lines.append("      <Cells>")
        lines.append("        " + da(conn, "connectivity"))
        lines.append("        " + da(offsets, "offsets"))
        lines.append("        " + da(types, "types"))
        lines.append("      </Cells>")
    lines.append("    </Piece>")
    lines.append(f"  </{kind}>")
    lines.append('  <AppendedData encoding="raw">')
    head = ("\n".join(lines) + "\n   _").encode("utf-8")
    with open(path, "wb") as f:
        f.write(head)
        for chunk in app.chunks:
            f.write(chunk)
        f.write(b"\n  </AppendedData>\n</VTKFile>\n")
