"""What a plugin command needs from the core: common options, loading, saving.

Every command inherits the shared behaviour (one mesh in, one mesh out, checked) by using these:
``load_surface``/``load_volume`` check the input before work starts; ``save``
checks the output, refuses to overwrite an input without ``--force``, writes
atomically with provenance and a sidecar ``OUT.json``.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Annotated, Iterable, Optional

import typer

from .errors import CardiomeshError, InputError, MeshError, OutputRefused
from .mesh import Surface, VolumeMesh
from .values import parse_point  # noqa: F401  (the commands' import place)

def _output_help() -> str:
    from .io.formats import extensions_text

    return f"Output file; the format follows the extension ({extensions_text()})."


Output = Annotated[Path, typer.Option("--output", "-o", help=_output_help())]
Force = Annotated[bool, typer.Option("--force", help="Allow the output to overwrite an input file.")]
TagsArray = Annotated[Optional[str], typer.Option("--tags-array", help="Cell array that holds the tags (default CellEntityIds; when absent, tag, tags, gmsh:physical, medit:ref, RegionId, ... are recognised and the one used is reported).")]
Json = Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout (for scripts).")]
InputFile = Annotated[Path, typer.Argument(help="Input mesh file.", show_default=False, metavar="INPUT")]


def parse_int_list(text: str | None, what: str = "tags") -> list[int]:
    """'5,6,7' -> [5, 6, 7]; a clear error for anything else.  A tag name (BASE) stands
    for its number when the command knows it: from ``--tag-names`` or the names of
    the meshes it has read (``cardiomesh_cli.io.tagnames``)."""
    from .io.tagnames import known_names, resolve

    if text is None or str(text).strip() == "":
        return []
    out = []
    for part in str(text).replace(";", ",").split(","):
        part = part.strip()
        if not part:
            continue
        try:
            out.append(int(part))
        except ValueError:
            tag = resolve(part)
            if tag is None:
                names = known_names()
                hint = ("known names: " + ", ".join(f"{n}={t}" for t, n in sorted(names.items()))) if names else \
                    "give a comma-separated list such as 5,6,7 (names need --tag-names 5=BASE or a file that names its tags)"
                raise InputError(f"{what}: {part!r} is not an integer or a known tag name", hint=hint) from None
            out.append(tag)
    from .values import check_int32

    for v in out:
        check_int32(v, what)
    return out


@contextlib.contextmanager
def reporting(path: str | Path | None = None, *, files: dict | None = None, **flags: str):
    """Run an algorithm the way a command reports its errors: a parameter name at the
    start of a message becomes the option (``flags`` maps the names whose option is
    not ``--name-with-dashes``, e.g. ``sigma="--min"``), and an error that names no
    file names ``path`` (the command's input)::

        with reporting(input, sigma="--min"):
            out = thicken_surface(s, sigma=sigma)
    """
    try:
        yield
    except CardiomeshError as exc:
        new = exc.as_command(path, flags, files)
        if new is exc:
            raise
        raise new from None


def tune_process() -> None:
    """For a command that multiplies no large matrices, called first in its body: one
    OpenBLAS thread (when numpy is not imported yet) and, with glibc, the memory of freed
    arrays (up to 32 MB each) kept in the process for the next ones instead of returned
    to the system.  OpenBLAS starts a thread per core when numpy is imported (~0.05 s of
    CPU) and a small least-squares fit on them cost 0.07 s instead of 0.5 ms on a busy
    machine (connect surfaces fits each ring); every large temporary was fresh memory,
    each page faulted in on first touch (connect surfaces at 1M triangles: 1.69 -> 1.48 s,
    tag simple-array 0.86 -> 0.74 s).  The peak is unchanged (freed blocks are reused, not
    added).  OpenBLAS reads the variable when it loads; the environment of anything
    started later is left as it was.  The memory part is a no-op off Linux/glibc."""
    import sys

    if "numpy" not in sys.modules and "OPENBLAS_NUM_THREADS" not in os.environ:
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        try:
            import numpy  # noqa: F401
        finally:
            del os.environ["OPENBLAS_NUM_THREADS"]
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 32 << 20)    # M_MMAP_THRESHOLD: blocks below 32 MB from the heap
        libc.mallopt(-1, 1 << 30)     # M_TRIM_THRESHOLD: do not give the heap's top back
    except (OSError, AttributeError):
        pass


def _read(path: str | Path, tags_array: str | None = None):
    from .io import read_mesh
    from .io.tagnames import note_loaded

    mesh = read_mesh(path, tags_array)
    note_loaded(mesh, path)
    return mesh


def _check_kind(mesh, kind: str | None, path) -> None:
    if kind == "surface" and isinstance(mesh, VolumeMesh):
        raise InputError("is a volume mesh; this command needs a triangle surface", path,
                         hint="extract the boundary first, or pass a surface file")
    if kind == "volume" and isinstance(mesh, Surface):
        raise InputError("is a surface; this command needs a volume mesh", path,
                         hint="mesh it first with 'cardiomesh tetmesh'")


def _contract_kind(declared: str | None, wanted: str, path) -> None:
    if declared not in (None, "mesh", wanted):
        raise RuntimeError(f"plugin contract: {path} is declared a {declared} input but loaded as a {wanted}")


def load_mesh(path: str | Path, tags_array: str | None = None, *, require: Iterable[str] | None = None):
    """Read a mesh; ``--tag-names`` apply to it and its tag names become known to the
    command (tag options accept them, outputs carry them).  Inside a command, the kind and
    requirements its plugin declares for this file are checked (:mod:`.plugin`)."""
    from .plugin import input_checks

    kind, reqs = input_checks(path, None if require is None else list(require), default=())
    mesh = _read(path, tags_array)
    _check_kind(mesh, kind, path)
    if reqs:
        from .validate import ensure

        ensure(mesh, reqs, path)
    return mesh


from .plugin import DEFAULT_INPUT_REQUIREMENTS  # noqa: E402  (re-exported)


def load_surface(path: str | Path, tags_array: str | None = None, *,
                 require: Iterable[str] | None = None, need_tags: bool = False) -> Surface:
    """Read a triangle surface and check it: what the running plugin declares for this
    file (``Plugin.requires``) plus ``require``; without either, ``finite`` and
    ``no_degenerate``.  ``need_tags`` adds ``tags``."""
    from .plugin import input_checks
    from .validate import ensure

    kind, reqs = input_checks(path, None if require is None else list(require))
    _contract_kind(kind, "surface", path)
    mesh = _read(path, tags_array)
    _check_kind(mesh, "surface", path)
    if need_tags and "tags" not in reqs:
        reqs.append("tags")
    ensure(mesh, reqs, path)
    return mesh


def load_volume(path: str | Path, tags_array: str | None = None, *,
                require: Iterable[str] | None = None) -> VolumeMesh:
    """Read a volume mesh and check it: what the running plugin declares for this file
    plus ``require``; without either, ``finite`` and ``no_inverted``."""
    from .plugin import input_checks
    from .validate import ensure

    kind, reqs = input_checks(path, None if require is None else list(require), default=("finite", "no_inverted"))
    _contract_kind(kind, "volume", path)
    mesh = _read(path, tags_array)
    _check_kind(mesh, "volume", path)
    ensure(mesh, reqs, path)
    return mesh


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def save(mesh: Surface | VolumeMesh, output: str | Path, *, inputs: Iterable[str | Path] = (),
         force: bool = False, tags_array: str | None = None, drop_tags: bool = False,
         require: Iterable[str] = (), msh_version: str = "4.1", sidecar: bool = True,
         extra: dict | None = None, hint: str | None = None) -> list[Path]:
    """Validate and write ``mesh`` to ``output`` atomically, with provenance
    (``hint``: what to do when the result fails its checks).  The checks are ``finite``,
    the running plugin's ``guarantees`` for this output and ``require``."""
    from . import console, provenance
    from .io import write_mesh
    from .validate import failures

    output = Path(output)
    inputs = [Path(p) for p in inputs]
    for p in inputs:
        if _same_file(p, output) and not force:
            raise InputError("output would overwrite an input", output, hint="choose another name or pass --force")
    from .plugin import output_checks

    # finite, what the running plugin guarantees for this output, and what the caller adds
    problems = failures(mesh, output_checks(output, require))
    if problems:
        raise OutputRefused(f"result not written: {problems[0]}", output, hint=hint)
    mesh.field_data.pop("_original_point_ids", None)
    from .io.tagnames import names_for_output, set_names

    names = {} if drop_tags else names_for_output(mesh)
    set_names(mesh, names)
    rec = provenance.record(inputs, extra, output=output)
    from .pipeline_store import in_memory

    if in_memory(output):  # a pipeline intermediate: the pipeline writes what it keeps
        return write_mesh(mesh, output, tags_array=tags_array, drop_tags=drop_tags,
                          msh_version=msh_version, provenance=rec)
    written = write_with_sidecar(
        output, lambda: write_mesh(mesh, output, tags_array=tags_array, drop_tags=drop_tags,
                                   msh_version=msh_version, provenance=rec), rec if sidecar else None, names)
    console.info(f"wrote {', '.join(str(p) for p in written)}")
    return written


def sidecar_path(output: str | Path) -> Path:
    output = Path(output)
    return output.with_name(output.name + ".json")


def write_with_sidecar(output: str | Path, write, rec: dict | None,
                       tag_names: dict[int, str] | None = None) -> list[Path]:
    """Run ``write()`` (which writes ``output`` atomically and returns the files written),
    then the sidecar, in an order that never pairs a new target with an old sidecar:
    the old sidecar is first renamed aside (a temporary name, so a kill leaves it for
    the next write to clean), the target is renamed into place, then the new sidecar.
    A kill at any moment leaves the old pair, the old target alone, the new target
    alone, or the new pair.  A failed write puts the old sidecar back.  ``tag_names``
    go into the sidecar too (:func:`write_sidecar`)."""
    from .io import TMP_PREFIX

    side = sidecar_path(output)
    aside = None
    try:
        present = side.exists() or side.is_symlink()
    except OSError:  # e.g. a name too long: the write below reports it
        present = False
    if rec is not None and present:
        aside = side.with_name(f"{TMP_PREFIX}{os.getpid()}-aside-{side.name}")
        try:
            os.replace(side, aside)
        except OSError:
            aside = None
    try:
        written = [Path(p) for p in write()]
    except BaseException:
        if aside is not None:
            try:
                os.replace(aside, side)
            except OSError:
                pass
        raise
    if aside is not None:
        try:
            os.unlink(aside)
        except OSError:
            pass
    if rec is not None:
        write_sidecar(output, rec, written, tag_names)
    return written


def write_sidecar(output: str | Path, rec: dict, written: Iterable[str | Path],
                  tag_names: dict[int, str] | None = None) -> Path:
    """The provenance sidecar ``OUT.json`` next to ``output``, written atomically, with
    the sha256 of each file it describes (``sha256``: name → hash), so a reader can tell
    whether the sidecar belongs to the file beside it (:func:`sidecar_matches`), and
    ``tag_names`` {"5": "BASE", ...} when the output's tags have names."""
    from .io import atomic_write
    from .provenance import file_sha256

    side = sidecar_path(output)
    written = [Path(p) for p in written]
    hashes = {p.name: file_sha256(p) for p in written if p.is_file()}
    doc = {"provenance": rec, "files": [p.name for p in written], "sha256": hashes}
    if tag_names:
        doc["tag_names"] = {str(t): n for t, n in sorted(tag_names.items())}
    text = json.dumps(doc, indent=2, sort_keys=True) + "\n"
    atomic_write(side, lambda tmp: Path(tmp).write_text(text))
    return side


def sidecar_matches(path: str | Path) -> bool | None:
    """Whether ``PATH.json`` describes ``path`` (its recorded sha256 equals the file's):
    None when there is no sidecar or it records no hash, False when it describes
    another file."""
    from .provenance import file_sha256

    path = Path(path)
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        hashes = json.loads(side.read_text()).get("sha256")
    except (ValueError, AttributeError, OSError, UnicodeDecodeError):
        return False
    if hashes is None:  # written before sidecars recorded hashes
        return None
    if not isinstance(hashes, dict) or path.name not in hashes:
        return False
    return hashes[path.name] == file_sha256(path)


__all__ = ["Output", "Force", "TagsArray", "Json", "InputFile", "parse_int_list", "parse_point",
           "load_mesh", "load_surface", "load_volume", "require_tags_exist", "require_point_array",
           "save", "write_sidecar", "write_with_sidecar", "sidecar_matches", "sidecar_path", "InputError", "MeshError", "OutputRefused"]


def __getattr__(name: str):
    """``require_point_array`` / ``require_tags_exist`` (checks of a mesh's content,
    defined in :mod:`cardiomesh_cli.validate`) importable from here, as the commands
    do, without importing the validation at start-up."""
    if name in ("require_point_array", "require_tags_exist"):
        from . import validate

        return getattr(validate, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
