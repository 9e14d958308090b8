"""What the format readers and writers share: the tag array names recognised on
read, the conversion to a meshio-like mesh, atomic writes (and the clean-up of what a
killed write left), Abaqus-style cell sets, the provenance comment marker.  The
package's ``read_mesh``/``write_mesh`` and every format module import from here (never
from the package), so the format registry has no import cycle."""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path

from ..errors import InputError
from ..mesh import DEFAULT_TAGS_ARRAY, Surface, VolumeMesh
from .tagnames import get as get_names
from .tagnames import to_field_data

TAG_ARRAY_CANDIDATES = (DEFAULT_TAGS_ARRAY, "tag", "tags", "Tag", "Tags", "gmsh:physical",
                        "medit:ref", "RegionId", "region", "Region", "regions", "ElementTag",
                        "elemTag", "material", "Material", "MaterialIds", "cell_tags")

def to_meshio(mesh: Surface | VolumeMesh, tags_name: str = DEFAULT_TAGS_ARRAY, with_tags: bool = True,
              lite: bool = False):
    """A meshio.Mesh (``lite``: a :class:`.vtkxml.LiteMesh` with the same attributes, for the
    VTK writers, without importing meshio)."""
    import numpy as np
    if lite:
        from . import vtkxml as meshio  # CellBlock and Mesh with meshio's attributes
    else:
        import meshio

    if isinstance(mesh, Surface):
        cells = [meshio.CellBlock("triangle", mesh.triangles)]
        cell_data = {k: [v] for k, v in mesh.cell_data.items()}
        if with_tags and mesh.tags is not None:
            cell_data[tags_name] = [mesh.tags]
    else:
        cells = [meshio.CellBlock(mesh.cell_type, mesh.cells)]
        if mesh.n_faces:
            cells.append(meshio.CellBlock(mesh.face_type, mesh.faces))
        cell_data = {}
        for k, v in mesh.cell_data.items():
            if mesh.n_faces:
                fv = mesh.face_data.get(k)
                if fv is None:
                    fv = np.zeros((mesh.n_faces,) + v.shape[1:], v.dtype)
                cell_data[k] = [v, fv]
            else:
                cell_data[k] = [v]
        if with_tags and mesh.has_tags:
            vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(mesh.n_cells, np.int32)
            ft = mesh.face_tags if mesh.face_tags is not None else np.zeros(mesh.n_faces, np.int32)
            cell_data[tags_name] = [vt, ft] if mesh.n_faces else [vt]
    field_data = to_field_data(mesh, get_names(mesh)) if with_tags else {}
    return meshio.Mesh(mesh.points, cells, point_data=dict(mesh.point_data), cell_data=cell_data,
                       field_data=field_data)


#: temporary files of an atomic write: ``.cardiomesh-tmp-<pid>-<random>-<target name>``
#: (the target's name last, so writers that go by the extension still see it)
TMP_PREFIX = ".cardiomesh-tmp-"
_STARTED = time.time()


def _tmp_path(path: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{os.getpid()}-", suffix=f"-{path.name}", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs.  A killed writer whose parent is gone can
    stay a zombie (state Z) until something reaps it, which ``kill(pid, 0)`` cannot
    tell from a live process: /proc says it, where there is one."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in (b"Z", b"X")


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Remove the temporary files a killed write left in ``folder``: named by
    :data:`TMP_PREFIX`, older than this process, whose writer process is gone."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        if not e.name.startswith(TMP_PREFIX):
            continue
        try:
            pid = int(e.name[len(TMP_PREFIX):].split("-", 1)[0])
        except ValueError:
            continue
        try:
            if pid == os.getpid() or _pid_alive(pid) or e.stat(follow_symlinks=False).st_mtime > _STARTED:
                continue
            os.unlink(e.path)
            removed.append(Path(e.path))
        except OSError:
            continue
    return removed


def _output_error(exc: OSError, path: Path) -> InputError:
    import errno

    why = {errno.EACCES: "permission denied", errno.EPERM: "permission denied", errno.EROFS: "read-only file system",
           errno.ENAMETOOLONG: "file name too long", errno.ENOTDIR: "a parent is a file, not a folder",
           errno.EEXIST: "a parent is a file, not a folder", errno.ENOSPC: "no space left on the device",
           errno.EDQUOT: "disk quota exceeded", errno.EISDIR: "is a folder"}.get(exc.errno, exc.strerror or str(exc))
    return InputError(f"cannot write the output: {why}", path, hint="choose another output path")


def atomic_write(path: Path, writer) -> None:
    """Write through ``writer(tmp_path)`` then rename: never a partial target.  Stale
    temporaries of killed writes in the same folder are removed first; a folder that
    cannot be written is an InputError (exit 2) naming ``path``."""
    path = Path(path)
    try:
        if len(path.name.encode()) + len(TMP_PREFIX) + 24 > 255:
            raise OSError(36, "File name too long")  # ENAMETOOLONG, for the temporary name too
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path.parent)
        tmp = _tmp_path(path)
    except OSError as exc:
        raise _output_error(exc, path) from None
    try:
        writer(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, (FileNotFoundError,)):
            raise _output_error(exc, path) from None
        raise


def _tags_per_block(mesh) -> list[np.ndarray]:
    import numpy as np
    if isinstance(mesh, Surface):
        return [mesh.tags.astype(np.int32)]
    vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(mesh.n_cells, np.int32)
    out = [vt.astype(np.int32)]
    if mesh.n_faces:
        ft = mesh.face_tags if mesh.face_tags is not None else np.zeros(mesh.n_faces, np.int32)
        out.append(ft.astype(np.int32))
    return out


def abaqus_set_name(name: str) -> str:
    """An Abaqus set name: letters, digits and underscores, starting with a letter."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name.strip())
    return out if out[:1].isalpha() else "N_" + out


def _cell_sets(mesh) -> dict[str, list[np.ndarray]]:
    """``TAG_<id>`` for every tag (the number), and the tag's name as a second set
    with the same elements when it has one."""
    import numpy as np

    from ..kernels.topology import unique_sorted
    per_block = _tags_per_block(mesh)
    values = unique_sorted(np.concatenate(per_block))
    sets = {f"TAG_{int(v)}": [np.flatnonzero(t == v) for t in per_block] for v in values}
    for t, name in get_names(mesh).items():
        key = f"TAG_{int(t)}"
        set_name = abaqus_set_name(name)
        if key in sets and set_name not in sets:
            sets[set_name] = sets[key]
    return sets



PROVENANCE_COMMENT = "cardiomesh provenance "
