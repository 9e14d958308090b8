"""openCARP's text mesh format: ``.pts`` (points), ``.elem`` (elements with tags),
``.surf`` (boundary faces with tags, for volume meshes) and ``.lon`` (fibres).

Coordinates are written in the mesh's own units; openCARP expects micrometres,
so scale a millimetre mesh by 1000 before simulating (``cardiomesh convert --scale``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..mesh import Surface, VolumeMesh

CARP_CODE = {"tetra": "Tt", "hexahedron": "Hx", "triangle": "Tr", "quad": "Qd"}
CODE_WIDTH = {"Tt": 4, "Hx": 8, "Tr": 3, "Qd": 4}
CODE_TYPE = {v: k for k, v in CARP_CODE.items()}
FIBRE_NAMES = ("fibers", "fiber", "fibres", "fibre")
SHEET_NAMES = ("sheets", "sheet")


def _base(path: Path) -> Path:
    return path.with_suffix("")


def _write_table(path: Path, header: str, rows_text) -> None:
    from .common import atomic_write

    def w(tmp):
        with open(tmp, "w") as f:
            f.write(header)
            rows_text(f)
    atomic_write(path, w)


def _write_cells(f, code: str, conn: np.ndarray, tags: np.ndarray | None):
    if len(conn) == 0:
        return
    t = tags if tags is not None else np.zeros(len(conn), np.int64)
    data = np.hstack([conn.astype(np.int64), t.reshape(-1, 1).astype(np.int64)])
    np.savetxt(f, data, fmt=f"{code}" + " %d" * data.shape[1])


def write_carp(mesh: Surface | VolumeMesh, path: Path, drop_tags: bool = False) -> list[Path]:
    base = _base(path)
    pts = base.with_suffix(".pts")
    elem = base.with_suffix(".elem")
    written = [pts, elem]
    _write_table(pts, f"{mesh.n_points}\n", lambda f: np.savetxt(f, mesh.points, fmt="%.17g"))
    if isinstance(mesh, Surface):
        code, conn, tags = "Tr", mesh.triangles, None if drop_tags else mesh.tags
        cell_data = mesh.cell_data
    else:
        code, conn, tags = CARP_CODE[mesh.cell_type], mesh.cells, None if drop_tags else mesh.volume_tags
        cell_data = mesh.cell_data
    _write_table(elem, f"{len(conn)}\n", lambda f: _write_cells(f, code, conn, tags))
    if isinstance(mesh, VolumeMesh) and mesh.n_faces:
        surf = base.with_suffix(".surf")
        fcode = CARP_CODE[mesh.face_type]
        _write_table(surf, f"{mesh.n_faces}\n",
                     lambda f: _write_cells(f, fcode, mesh.faces, None if drop_tags else mesh.face_tags))
        written.append(surf)
    fib = next((cell_data[n] for n in FIBRE_NAMES if n in cell_data), None)
    if fib is not None:
        fib = np.asarray(fib, np.float64).reshape(len(conn), -1)
        sheets = next((cell_data[n] for n in SHEET_NAMES if n in cell_data), None)
        if sheets is not None and fib.shape[1] == 3:
            fib = np.hstack([fib, np.asarray(sheets, np.float64).reshape(len(conn), 3)])
        ndir = fib.shape[1] // 3
        lon = base.with_suffix(".lon")
        _write_table(lon, f"{ndir}\n", lambda f: np.savetxt(f, fib, fmt="%.9g"))
        written.append(lon)
    return written


def _read_cells(path: Path, n_points: int):
    lines = path.read_text().split("\n")
    try:
        count = int(lines[0].split()[0])
    except (IndexError, ValueError):
        raise InputError("not an openCARP element file (first line must be the element count)", path) from None
    body = [ln.split() for ln in lines[1:1 + count] if ln.strip()]
    if len(body) != count:
        raise InputError(f"truncated: header says {count} elements, found {len(body)}", path)
    groups: dict[str, list[list[str]]] = {}
    for tok in body:
        groups.setdefault(tok[0], []).append(tok[1:])
    out = []
    for code, rows in groups.items():
        if code not in CODE_WIDTH:
            raise InputError(f"unsupported openCARP element type {code!r}", path)
        w = CODE_WIDTH[code]
        try:
            arr = np.array([r[:w + 1] if len(r) > w else r[:w] + ["0"] for r in rows], dtype=np.int64)
        except ValueError:
            raise InputError("non-integer element index", path) from None
        out.append((CODE_TYPE[code], arr[:, :w], arr[:, w].astype(np.int32)))
    return out


def read_carp(path: Path):
    import meshio

    base = _base(path)
    pts = base.with_suffix(".pts")
    elem = base.with_suffix(".elem")
    for p in (pts, elem):
        if not p.exists():
            raise InputError("no such file (an openCARP mesh needs .pts and .elem)", p)
        if p.stat().st_size == 0:
            raise InputError("empty file (0 bytes)", p)
    text = pts.read_text().split("\n", 1)
    try:
        n = int(text[0].split()[0])
        points = np.loadtxt(text[1].splitlines(), dtype=np.float64, ndmin=2) if n else np.zeros((0, 3))
    except (ValueError, IndexError):
        raise InputError("unreadable openCARP points file", pts) from None
    if points.shape != (n, 3):
        raise InputError(f"truncated: header says {n} points, found {points.shape[0]}", pts)
    blocks = _read_cells(elem, n)
    surf = base.with_suffix(".surf")
    if surf.exists() and surf.stat().st_size:
        blocks += _read_cells(surf, n)
    cells = [meshio.CellBlock(t, c) for t, c, _ in blocks]
    cell_data = {"CellEntityIds": [t for *_, t in blocks]}
    lon = base.with_suffix(".lon")
    if lon.exists() and lon.stat().st_size:
        ltext = lon.read_text().split("\n", 1)
        ndir = int(ltext[0].split()[0])
        fib = np.loadtxt(ltext[1].splitlines(), dtype=np.float64, ndmin=2)
        first = len(blocks[0][1])
        if fib.shape[0] == first:
            cell_data["fibers"] = [fib[:, :3]] + [np.zeros((len(c), 3)) for _, c, _ in blocks[1:]]
            if ndir == 2:
                cell_data["sheets"] = [fib[:, 3:6]] + [np.zeros((len(c), 3)) for _, c, _ in blocks[1:]]
    return meshio.Mesh(points, cells, cell_data=cell_data)
