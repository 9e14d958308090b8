"""Look at a file's first bytes before handing it to a reader.

VTK's readers return an *empty* dataset for empty, truncated and wrong-format
files and log the error instead of raising; checking the content first gives a
clear one-line error instead.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

GZIP_MAGIC = b"\x1f\x8b"


def _looks_like_binary_stl(head: bytes, size: int) -> bool:
    if len(head) < 84:
        return False
    n = int.from_bytes(head[80:84], "little")
    return 84 + 50 * n == size


def describe_content(head: bytes, size: int) -> str:
    h = head.lstrip()
    if head[:2] == GZIP_MAGIC:
        return "gzip-compressed data"
    if h.startswith(b"<?xml") or h.startswith(b"<VTKFile"):
        return "a VTK XML file"
    if h.startswith(b"# vtk DataFile"):
        return "a legacy VTK file"
    if h.startswith(b"solid") or _looks_like_binary_stl(head, size):
        return "an STL file"
    if h.startswith(b"$MeshFormat"):
        return "a Gmsh MSH file"
    if h.startswith(b"ply"):
        return "a PLY file"
    if h.startswith(b"OFF"):
        return "an OFF file"
    if b"MeshVersionFormatted" in h[:200]:
        return "a Medit mesh file"
    return "unrecognised content"


def check_file(path: Path) -> Path:
    """Raise a clear error for missing/empty/wrong-content files.

    Returns the path to read.
    """
    if not path.exists():
        raise InputError("no such file", path)
    if path.is_dir():
        raise InputError("is a directory, not a mesh file", path)
    size = path.stat().st_size
    if size == 0:
        raise InputError("empty file (0 bytes)", path)
    with open(path, "rb") as f:
        head = f.read(512)
    if head[:2] == GZIP_MAGIC:
        raise InputError("gzip-compressed content, not a plain mesh file", path,
                         hint=f"decompress it first: gunzip -c {path.name} > plain{path.suffix}")
    return check_file_content(path, path, size)


def check_file_content(actual: Path, shown: Path, size: int) -> Path:
    with open(actual, "rb") as f:
        head = f.read(512)
    ext = shown.suffix.lower()
    what = describe_content(head, size)
    known = what != "unrecognised content"
    if ext in (".vtp", ".vtu") and what != "a VTK XML file":
        raise InputError(f"not a VTK XML file: {'the content is ' + what if known else 'unrecognised content'}", shown,
                         hint="rename it to the right extension" if known else None)
    if ext in (".vtp", ".vtu"):
        with open(actual, "rb") as f:
            f.seek(max(0, size - 256))
            tail = f.read()
        if b"</VTKFile>" not in tail:
            raise InputError("truncated or unreadable VTK XML file (no closing </VTKFile> tag)", shown)
    if ext == ".vtk" and what != "a legacy VTK file":
        raise InputError(f"not a legacy VTK file: {'the content is ' + what if known else 'unrecognised content'}", shown)
    return actual
