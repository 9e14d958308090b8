"""Reading and writing meshes, with tags mapped to each format's own notion.

Which formats exist, how each is read and written and what it keeps is the format
registry, :mod:`.formats` (one row per format).  Tags are written under
``CellEntityIds`` unless ``tags_array`` names another array.  Tag names:
:mod:`.tagnames`.  Pipeline intermediates are served from memory
(:mod:`cardiomesh_cli.pipeline_store`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import InputError
from ..mesh import DEFAULT_TAGS_ARRAY, Surface, VolumeMesh
from .common import (PROVENANCE_COMMENT, TAG_ARRAY_CANDIDATES, TMP_PREFIX, _pid_alive,  # noqa: F401  (re-exported)
                     abaqus_set_name, atomic_write, remove_stale_temporaries, to_meshio)
from .tagnames import TAG_NAMES_KEY, from_field_data

def _format(path: Path, what: str = "mesh format"):
    from . import formats

    fmt = formats.lookup(path)
    if fmt is None:
        raise InputError(f"unknown {what} {path.suffix or '(no extension)'}", path,
                         hint="known: " + " ".join(sorted(formats.all_extensions())))
    return fmt


# ---------------------------------------------------------------- reading


def _entry_meshio(entry, ext: str):
    """What reading a pipeline intermediate back would give (tags under the array it
    was written with, provenance as a VTK file carries it)."""
    kw = entry.write_kwargs
    m = to_meshio(entry.mesh.copy(), kw.get("tags_array") or DEFAULT_TAGS_ARRAY, not kw.get("drop_tags"))
    if entry.prov_text and ext in (".vtp", ".vtu", ".vtk"):
        m.field_data["cardiomesh_provenance"] = entry.prov_text
    return m


def read_raw(path: str | Path):
    """Read any supported file into a meshio.Mesh (no validation beyond readability)."""
    from .sniff import check_file

    shown = Path(path)
    if shown.is_dir():
        raise InputError("is a folder, not a mesh file", shown)
    fmt = _format(shown)
    entry = memory_entry(shown)
    if entry is not None:
        return _entry_meshio(entry, fmt.extension)
    if not fmt.sniff:
        return fmt.reader(shown, shown)
    actual = check_file(shown)
    try:
        return fmt.reader(actual, shown)
    finally:
        if actual != shown:
            try:
                os.unlink(actual)
            except OSError:
                pass


def _set_names(m, blocks, block_tags) -> dict[int, str]:
    """Names of Abaqus-style element sets (other than ``TAG_<id>``) that hold exactly
    the cells of one tag: cardiomesh writes ``TAG_5`` and ``BASE`` with the same cells."""
    import numpy as np
    from ..kernels.topology import unique_sorted
    out: dict[int, str] = {}
    tags = [block_tags(i) for i in range(len(blocks))]
    if any(t is None for t in tags):
        return out
    counts: dict[int, int] = {}
    for t in tags:
        u, c = np.unique(t, return_counts=True)
        for a, b in zip(u.tolist(), c.tolist()):
            counts[a] = counts.get(a, 0) + b
    for k, per_block in m.cell_sets.items():
        if re.match(r"^TAG_-?\d+$", k):
            continue
        vals, n = [], 0
        for i, ids in enumerate(per_block):
            if ids is not None and len(ids):
                ids = np.asarray(ids, np.int64)
                if ids.min() < 0 or ids.max() >= len(tags[i]):
                    vals = []
                    break
                vals.append(unique_sorted(tags[i][ids]))
                n += len(ids)
        vals = unique_sorted(np.concatenate(vals)) if vals else np.zeros(0)
        if len(vals) == 1 and counts.get(int(vals[0])) == n and int(vals[0]) not in out:
            out[int(vals[0])] = k
    return out


def _resolve_tags_name(mesh, tags_array: str | None, path: Path) -> str | None:
    names = list(mesh.cell_data.keys())
    if tags_array:
        if tags_array in names:
            return tags_array
        raise InputError(f"no cell array {tags_array!r} to read tags from", path,
                         hint="cell arrays: " + (", ".join(names) if names else "none"))
    for cand in TAG_ARRAY_CANDIDATES:
        if cand in names:
            return cand
    return None


def check_indices(conn: np.ndarray, n_points: int, path, what: str) -> None:
    """Connectivity indices must be in [0, n_points): VTK segfaults otherwise."""
    import numpy as np
    if conn.size == 0:
        return
    lo, hi = int(conn.min()), int(conn.max())
    if lo < 0 or hi >= n_points:
        bad = lo if lo < 0 else hi
        cell = int(np.flatnonzero((conn < 0).any(1) | (conn >= n_points).any(1))[0])
        raise InputError(f"connectivity index out of range: {what} {cell} uses vertex {bad} "
                         f"but the mesh has {n_points} points", path)


def from_meshio(m, path: str | Path = "<memory>", tags_array: str | None = None) -> Surface | VolumeMesh:
    """Build a Surface or VolumeMesh from a meshio.Mesh, mapping tags back."""
    import numpy as np
    from ..kernels.topology import unique_sorted
    from .. import console

    path = Path(path)
    points = np.asarray(m.points, dtype=np.float64)
    if points.ndim == 2 and points.shape[1] == 2:
        points = np.hstack([points, np.zeros((len(points), 1))])
    n = len(points)
    blocks = list(m.cells)
    ignored = {}
    for b in blocks:
        if b.data.shape[1] > 0:
            check_indices(np.asarray(b.data), n, path, f"{b.type} cell")
    kinds = {b.type for b in blocks}
    unsupported = kinds - {"triangle", "quad", "tetra", "hexahedron", "vertex", "line"}
    if unsupported:
        raise InputError(f"unsupported cell types: {', '.join(sorted(unsupported))}", path,
                         hint="cardiomesh reads triangles, quads, tetrahedra and hexahedra")
    tags_name = _resolve_tags_name(m, tags_array, path)
    if tags_name and tags_name != (tags_array or DEFAULT_TAGS_ARRAY):
        console.info(f"{path}: reading tags from cell array {tags_name!r}")
    # Abaqus / CARP style element sets named TAG_<id>
    set_tags = None
    if tags_name is None and getattr(m, "cell_sets", None):
        pat = re.compile(r"^TAG_(-?\d+)$")
        if any(pat.match(k) for k in m.cell_sets):
            set_tags = [np.zeros(len(b.data), np.int32) for b in blocks]
            for k, per_block in m.cell_sets.items():
                mt = pat.match(k)
                if not mt:
                    continue
                for i, ids in enumerate(per_block):
                    if ids is not None and len(ids):
                        set_tags[i][np.asarray(ids, np.int64)] = int(mt.group(1))
            tags_name = "element sets"

    def block_tags(i):
        if set_tags is not None:
            return set_tags[i]
        if tags_name is None:
            return None
        return np.asarray(m.cell_data[tags_name][i]).reshape(-1).astype(np.int32)

    def gather(types):
        sel = [i for i, b in enumerate(blocks) if b.type in types]
        return sel

    vol_ids = gather(("tetra", "hexahedron"))
    for b in blocks:
        if b.type in ("vertex", "line"):
            ignored[b.type] = ignored.get(b.type, 0) + len(b.data)
    point_data = {k: np.asarray(v) for k, v in m.point_data.items()
                  if not k.startswith(("gmsh:", "medit:")) and len(v) == n}
    skip = {tags_name, "gmsh:physical", "gmsh:geometrical", "medit:ref"}

    def cat_cell_data(sel):
        out = {}
        for k, per in m.cell_data.items():
            if k in skip:
                continue
            arrs = [np.asarray(per[i]) for i in sel]
            if arrs:
                try:
                    out[k] = np.concatenate(arrs)
                except ValueError:
                    pass
        return out

    def cat_tags(sel):
        parts = [block_tags(i) for i in sel]
        if not parts or any(p is None for p in parts):
            return None
        return parts[0] if len(parts) == 1 else np.concatenate(parts).astype(np.int32, copy=False)

    field = {k: v for k, v in (m.field_data or {}).items() if isinstance(v, str)}
    names = from_field_data(m.field_data)
    if set_tags is not None:  # Abaqus: TAG_<id> sets give the numbers, other sets the names
        names.update(_set_names(m, blocks, block_tags))
    if names:  # only names of tags the mesh has (a stray 2-integer field array is no name)
        parts = [block_tags(i) for i in range(len(blocks)) if blocks[i].type not in ("vertex", "line")]
        present = set(unique_sorted(np.concatenate([p for p in parts if p is not None])).tolist()) \
            if any(p is not None for p in parts) else set()
        names = {t: n for t, n in names.items() if t in present}
    if names:
        field[TAG_NAMES_KEY] = dict(sorted(names.items()))
    if vol_ids:
        vtypes = {blocks[i].type for i in vol_ids}
        if len(vtypes) > 1:
            raise InputError("mixed tetrahedra and hexahedra are not supported", path)
        ctype = vtypes.pop()
        ftype = "triangle" if ctype == "tetra" else "quad"
        face_ids = gather((ftype,))
        cells = np.concatenate([np.asarray(blocks[i].data, np.int64) for i in vol_ids])
        width = 3 if ftype == "triangle" else 4
        faces = (np.concatenate([np.asarray(blocks[i].data, np.int64) for i in face_ids])
                 if face_ids else np.zeros((0, width), np.int64))
        vt = cat_tags(vol_ids)
        ft = cat_tags(face_ids) if face_ids else (None if vt is None else np.zeros(0, np.int32))
        return VolumeMesh(points, cells, ctype, vt, faces, ft, point_data,
                          cat_cell_data(vol_ids), cat_cell_data(face_ids), field, tags_name)
    tri_ids = gather(("triangle",))
    quad_ids = gather(("quad",))
    if quad_ids:
        raise InputError(f"surface has {sum(len(blocks[i].data) for i in quad_ids)} quads; cardiomesh surfaces are triangles", path,
                         hint="triangulate it first")
    # one block (every surface file): its array as it is (the reader's own, not copied)
    tris = (np.asarray(blocks[tri_ids[0]].data, np.int64) if len(tri_ids) == 1 else
            np.concatenate([np.asarray(blocks[i].data, np.int64) for i in tri_ids])
            if tri_ids else np.zeros((0, 3), np.int64))
    return Surface(points, tris, cat_tags(tri_ids), point_data, cat_cell_data(tri_ids), field, tags_name)


def read_mesh(path: str | Path, tags_array: str | None = None) -> Surface | VolumeMesh:
    """Read a surface or volume mesh.  Raises InputError for unreadable files,
    empty meshes and out-of-range connectivity; other defects are left for
    :mod:`cardiomesh_cli.validate` to report."""
    path = Path(path)
    raw = read_raw(path)
    mesh = from_meshio(raw, path, tags_array)
    n_cells = mesh.n_cells
    if mesh.n_points == 0 and n_cells == 0:
        raise InputError("mesh has no points and no cells", path)
    if n_cells == 0:
        kinds = sorted({b.type for b in raw.cells})
        raise InputError("mesh has no cells" + (f" (only {', '.join(kinds)})" if kinds else
                         " (only a point cloud: truncated or not a mesh?)"), path)
    if path.suffix.lower() in (".msh", ".mesh") and "cardiomesh_provenance" not in mesh.field_data and memory_entry(path) is None:
        prov = read_header_provenance(path)
        if prov:
            mesh.field_data["cardiomesh_provenance"] = prov
    return mesh


# ---------------------------------------------------------------- writing


def write_mesh(mesh: Surface | VolumeMesh, path: str | Path, *, tags_array: str | None = None,
               drop_tags: bool = False, msh_version: str = "4.1", provenance: dict | None = None) -> list[Path]:
    """Write atomically with the writer the format registry names for the extension.
    Returns the files written (CARP and XDMF write several)."""
    import numpy as np
    from ..kernels.topology import unique_sorted
    from . import formats

    path = Path(path)
    fmt = _format(path, "output format")
    ext = path.suffix.lower()
    if isinstance(mesh, VolumeMesh) and not fmt.volumes:
        raise InputError(f"{ext} cannot hold a volume mesh", path,
                         hint="use " + ", ".join(formats.volume_extensions()))
    if not fmt.keeps_tags and mesh.has_tags and not drop_tags:
        raise InputError(f"{ext[1:].upper()} cannot store tags; the mesh has tags "
                         f"{', '.join(map(str, unique_sorted(mesh.tags)))}", path,
                         hint="pass --drop-tags to write it without them, or use .vtp")
    prov_text = None
    if provenance is not None:
        from ..provenance import dumps

        prov_text = dumps(provenance)
    if in_memory(path):  # a pipeline intermediate: kept in memory, never on disk
        keep(path, mesh, dict(tags_array=tags_array, drop_tags=drop_tags, msh_version=msh_version),
             provenance, prov_text)
        return [path]
    job = formats.WriteJob(tags_array or DEFAULT_TAGS_ARRAY, not drop_tags, msh_version, prov_text)
    return [Path(p) for p in fmt.writer(mesh, path, job)]


def read_header_provenance(path: str | Path) -> str | None:
    """The provenance JSON written into a Gmsh ``$Comments`` section or a Medit
    ``#`` comment (both appended at the end of the file), or None."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - (1 << 16)))
            tail = f.read().decode("utf-8", "replace")
    except OSError:
        return None
    i = tail.rfind(PROVENANCE_COMMENT)
    if i < 0:
        return None
    return tail[i + len(PROVENANCE_COMMENT):].split("\n", 1)[0].strip() or None


# pipeline intermediates: the store lives next to the pipeline; read_raw and write_mesh consult it
from ..pipeline_store import in_memory, keep, memory_entry, memory_folder  # noqa: E402,F401
