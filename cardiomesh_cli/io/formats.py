"""The format registry: one row per mesh format, registered with :func:`register`.

A row says how to read and write the format and what it keeps (tags, tag names, arrays,
cell types, provenance).  Everything else is derived from the rows: the extensions
``read_mesh``/``write_mesh`` accept and which hold volumes or tags
(:mod:`cardiomesh_cli.io`), the format list in ``convert --help`` and ``--output``'s
help, and the README's format table (``python -m cardiomesh_cli.io.formats --readme``
prints it; ``tests/test_docs.py`` checks the README's copy between its markers).

A reader is ``reader(actual, shown) -> meshio-like Mesh``: ``actual`` is the file to
parse (a decompressed copy when the input was gzipped), ``shown`` the path the user
gave, for messages.  A writer is ``writer(mesh, path, job) -> [files written]`` with
``job`` a :class:`WriteJob`.  Importing this module costs no numpy, meshio or VTK: the
readers and writers import what they need when called.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable


@dataclass(frozen=True)
class WriteJob:
    """What a writer is asked for besides the mesh and the path."""

    tags_name: str  #: the cell array the tags go under (VTK, XDMF)
    with_tags: bool  #: False with --drop-tags
    msh_version: str = "4.1"
    provenance: str | None = None  #: the provenance JSON to embed where the format has room


@dataclass(frozen=True)
class Format:
    name: str  #: e.g. "VTK XML polydata"
    extensions: tuple[str, ...]  #: the first names the format; the others are read and written as it
    reader: Callable
    writer: Callable
    surfaces: bool = True
    volumes: bool = False
    keeps_tags: bool = True  #: False: writing a tagged mesh needs --drop-tags
    sniff: bool = True  #: the content is checked before parsing (compressed, empty, not a mesh)
    files: str = ""  #: extra files beside the main one, for the table
    cells: str = "triangles"  #: cell types it holds
    tags: str = "–"  #: how tags are stored
    tag_names: str = "–"
    arrays: str = "–"  #: which arrays it keeps
    provenance: str = "sidecar"  #: where the provenance goes besides the sidecar
    read_back_by: str = "–"  #: clients that read it back in the tests

    @property
    def extension(self) -> str:
        return self.extensions[0]


FORMATS: dict[str, Format] = {}  #: name -> row, in registration order
_BY_EXTENSION: dict[str, Format] = {}


def register(fmt: Format) -> Format:
    """Add a row; every extension of it is looked up case-insensitively."""
    for ext in fmt.extensions:
        if ext in _BY_EXTENSION:
            raise ValueError(f"extension {ext} is already registered by {_BY_EXTENSION[ext].name}")
        _BY_EXTENSION[ext] = fmt
    FORMATS[fmt.name] = fmt
    return fmt


def lookup(path) -> Format | None:
    """The row of ``path``'s extension, or None."""
    return _BY_EXTENSION.get(Path(path).suffix.lower())


def main_extensions() -> list[str]:
    """The extension that names each format, in registration order (.vtp .vtu ...)."""
    return [f.extension for f in FORMATS.values()]


def all_extensions() -> set[str]:
    return set(_BY_EXTENSION)


def surface_extensions() -> list[str]:
    return [f.extension for f in FORMATS.values() if f.surfaces]


def volume_extensions() -> list[str]:
    return [f.extension for f in FORMATS.values() if f.volumes]


def tagless_names() -> str:
    """``STL, PLY, OBJ, OFF``: the formats that cannot store tags."""
    return ", ".join(f.extension[1:].upper() for f in FORMATS.values() if not f.keeps_tags)


def extensions_text() -> str:
    """``.vtp .vtu .vtk ...``: the output formats, for option help."""
    return " ".join(main_extensions())


# ---------------------------------------------------------------- readers and writers


def _read_vtk(actual, shown):
    from .vtkio import read_vtk

    return read_vtk(actual, shown)


def _read_xdmf(actual, shown):
    from .common import TAG_ARRAY_CANDIDATES
    from .xdmf import read_xdmf

    return read_xdmf(actual, TAG_ARRAY_CANDIDATES)


def _read_carp(actual, shown):
    from .carp import read_carp

    return read_carp(shown)


def _meshio_reader(file_format: str):
    def read(actual, shown):
        import meshio

        from ..errors import InputError

        try:
            return meshio.read(str(actual), file_format=file_format)
        except InputError:
            raise
        except Exception as exc:
            msg = " ".join(str(exc).split())[:160] or type(exc).__name__
            ext = Path(shown).suffix.lower()
            raise InputError(f"unreadable {ext[1:].upper()} file ({msg})", shown) from None

    read.file_format = file_format
    return read


def _write_vtk(mesh, path, job: WriteJob):
    from .common import atomic_write, to_meshio
    from .vtkio import write_vtk

    m = to_meshio(mesh, job.tags_name, job.with_tags, lite=True)
    fields = {"cardiomesh_provenance": job.provenance} if job.provenance else None
    atomic_write(path, lambda tmp: write_vtk(m, tmp, fields))
    return [path]


def _write_msh(mesh, path, job: WriteJob):
    from .common import PROVENANCE_COMMENT, atomic_write, get_names
    from .gmshio import write_msh

    def w(tmp):
        write_msh(mesh, tmp, job.msh_version, True if job.with_tags else None, job.provenance,
                  names=get_names(mesh) if job.with_tags else None)
        if job.provenance:  # Gmsh (and meshio) skip unknown sections such as $Comments
            with open(tmp, "a") as f:
                f.write(f"$Comments\n{PROVENANCE_COMMENT}{job.provenance}\n$EndComments\n")

    atomic_write(path, w)
    return [path]


def _write_carp(mesh, path, job: WriteJob):
    from .carp import write_carp

    return write_carp(mesh, path, not job.with_tags)


def _write_xdmf(mesh, path, job: WriteJob):
    from .xdmf import write_xdmf

    return write_xdmf(mesh, path, tags_name=job.tags_name, with_tags=job.with_tags, provenance=job.provenance)


def _meshio_writer(file_format: str, tags_as: str | None = None, comment: str | None = None, **options):
    """A writer through meshio; ``tags_as``: "medit:ref" (Medit references) or "sets"
    (Abaqus element sets), else no tags (and no arrays) are written; ``comment``: the
    line prefix under which the provenance is appended."""

    def write(mesh, path, job: WriteJob):
        import meshio

        from .common import PROVENANCE_COMMENT, _cell_sets, _tags_per_block, atomic_write, to_meshio

        m = to_meshio(mesh, job.tags_name, False)
        if tags_as is not None:
            m.point_data, m.cell_data = {}, {}
            if job.with_tags and mesh.has_tags:
                if tags_as == "medit:ref":
                    m.cell_data = {"medit:ref": _tags_per_block(mesh)}
                else:
                    m.cell_sets = _cell_sets(mesh)

        def w(tmp):
            meshio.write(str(tmp), m, file_format=file_format, **options)
            if comment is not None and job.provenance:  # Medit readers skip '#' comment lines
                with open(tmp, "a") as f:
                    f.write(f"{comment}{PROVENANCE_COMMENT}{job.provenance}\n")

        atomic_write(path, w)
        return [path]

    return write


# ---------------------------------------------------------------- the rows

ALL_CELLS = "triangles, tetrahedra or hexahedra (+ boundary faces)"

register(Format(
    "VTK XML polydata", (".vtp",), _read_vtk, _write_vtk,
    tags="`CellEntityIds` cell array", tag_names="field data", arrays="point, cell", provenance="field data",
    read_back_by="pyvista/VTK (meshio has no VTP reader)"))
register(Format(
    "VTK XML unstructured grid", (".vtu",), _read_vtk, _write_vtk, volumes=True, cells=ALL_CELLS,
    tags="`CellEntityIds`", tag_names="field data", arrays="point, cell", provenance="field data",
    read_back_by="meshio, pyvista/VTK"))
register(Format(
    "legacy VTK 4.2", (".vtk",), _read_vtk, _write_vtk, volumes=True, cells=ALL_CELLS + "; surfaces as POLYDATA",
    tags="`CellEntityIds`", tag_names="field data", arrays="point, cell", provenance="field data",
    read_back_by="pyvista/VTK; meshio for volumes (it reads no POLYDATA and drops dataset field data)"))
register(Format(
    "Gmsh MSH 4.1 / 2.2", (".msh",), _meshio_reader("gmsh"), _write_msh, volumes=True, cells=ALL_CELLS,
    files="(`--msh-version`)", tags="physical groups (gmsh API)", tag_names="`$PhysicalNames`", provenance="`$Comments`",
    read_back_by="meshio, pyvista, DOLFINx `gmsh.read_from_msh` (names in `physical_groups`)"))
register(Format(
    "Medit", (".mesh",), _meshio_reader("medit"), _meshio_writer("medit", tags_as="medit:ref", comment="# "),
    volumes=True, cells=ALL_CELLS, tags="references", tag_names="sidecar", provenance="`#` comment",
    read_back_by="meshio, pyvista (`read_meshio`)"))
register(Format(
    "XDMF 3 + HDF5", (".xdmf", ".xmf"), _read_xdmf, _write_xdmf, volumes=True, cells=ALL_CELLS,
    files="(+ `.h5`, `_facets.xdmf`, `_facets.h5`)", tags="`CellEntityIds` attribute", tag_names="`Information`",
    arrays="point, cell, face", provenance="HDF5 root attribute",
    read_back_by="meshio, VTK's XDMF reader, DOLFINx `XDMFFile`"))
register(Format(
    "Abaqus", (".inp",), _meshio_reader("abaqus"), _meshio_writer("abaqus", tags_as="sets"), volumes=True, cells=ALL_CELLS,
    tags="element sets `TAG_<id>`", tag_names="a second set per name (`*ELSET, ELSET=BASE`)",
    read_back_by="meshio, pyvista (`read_meshio`)"))
register(Format(
    "openCARP", (".pts", ".elem"), _read_carp, _write_carp, volumes=True, sniff=False, cells=ALL_CELLS,
    files="+ `.elem` (+ `.surf`, `.lon`)", tags="element tags", tag_names="sidecar",
    arrays="fibres and sheets (`.lon`, from cell arrays `fibers`/`fibre` and `sheets`/`sheet`)",
    read_back_by="cardiomesh (the published text format)"))
for _name, _ext, _fmt, _opts in (("STL (binary)", ".stl", "stl", {"binary": True}), ("PLY", ".ply", "ply", {}),
                                 ("Wavefront OBJ", ".obj", "obj", {}), ("OFF", ".off", "off", {})):
    register(Format(_name, (_ext,), _meshio_reader(_fmt), _meshio_writer(_fmt, **_opts), keeps_tags=False,
                    tags="cannot: refused unless `--drop-tags`"))


# ---------------------------------------------------------------- generated documentation

README_START = "<!-- formats:start (generated from cardiomesh_cli/io/formats.py: python -m cardiomesh_cli.io.formats --update README.md) -->"
README_END = "<!-- formats:end -->"


def _yes(flag: bool, text: str = "yes") -> str:
    return text if flag else "–"


def readme_table() -> str:
    """The README's format table, one row per registered format."""
    cols = ("format", "extension", "surfaces", "volumes", "cells", "tags", "tag names", "arrays", "provenance",
            "read back by")
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for f in FORMATS.values():
        ext = f"`{f.extension}`" + (f" {f.files}" if f.files else "")
        lines.append("| " + " | ".join((f.name, ext, _yes(f.surfaces), _yes(f.volumes), f.cells, f.tags,
                                        f.tag_names, f.arrays, f.provenance, f.read_back_by)) + " |")
    return "\n".join(lines) + "\n"


def help_table() -> str:
    """The formats as ``convert --help`` lists them (plain text, one line each)."""
    rows = []
    for f in FORMATS.values():
        holds = "surfaces and volumes" if f.volumes else "surfaces"
        tags = "tags as " + f.tags.replace("`", "") if f.keeps_tags else "no tags (--drop-tags)"
        rows.append(f"{' '.join(f.extensions)}: {f.name}; {holds}; {tags}")
    return "\n\n".join(["Formats:", *rows])


def replace_between_markers(text: str) -> str:
    """``text`` (the README) with the table between the markers regenerated."""
    i, j = text.index(README_START), text.index(README_END)
    return text[:i + len(README_START)] + "\n\n" + readme_table() + "\n" + text[j:]


def _main(argv=None) -> int:
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m cardiomesh_cli.io.formats",
                                 description="Print (or update in README.md) the format table of the registry.")
    ap.add_argument("--update", type=Path, metavar="README", help="rewrite the table between the markers of README")
    a = ap.parse_args(argv)
    if a.update:
        a.update.write_text(replace_between_markers(a.update.read_text(encoding="utf-8")), encoding="utf-8")
        return 0
    sys.stdout.write(readme_table())
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
