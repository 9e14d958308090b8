"""The pipeline's in-memory store of intermediate meshes.

``cardiomesh run`` executes every step through the real command, with the intermediate
outputs under a work folder registered here (:class:`memory_folder`): ``write_mesh``
keeps them in memory (with the provenance it would have written, :func:`keep`) and
``read_raw`` / ``read_mesh`` serve them back (:func:`memory_entry`), so a pipeline never
parses or writes an intermediate file.  Files a plugin writes with its own writer land
in the (real, temporary) work folder as usual.  Importing this module is cheap.
"""

from __future__ import annotations

import os
from pathlib import Path


class MemoryEntry:
    def __init__(self, mesh, write_kwargs: dict, provenance: dict | None, prov_text: str | None):
        self.mesh = mesh
        self.write_kwargs = write_kwargs
        self.provenance = provenance
        self.prov_text = prov_text


_MEMORY: dict = {"roots": [], "entries": {}}


def _memory_key(path) -> str:
    return os.path.abspath(os.fspath(path))


def in_memory(path) -> bool:
    """True when ``path`` lies in a folder registered by :func:`memory_folder`."""
    if not _MEMORY["roots"]:
        return False
    key = _memory_key(path)
    return any(key.startswith(root + os.sep) for root in _MEMORY["roots"])


def keep(path, mesh, write_kwargs: dict, provenance: dict | None, prov_text: str | None) -> None:
    """What ``write_mesh`` does with a mesh written under a memory folder: keep a copy."""
    _MEMORY["entries"][_memory_key(path)] = MemoryEntry(mesh.copy(), write_kwargs, provenance, prov_text)


def memory_entry(path) -> MemoryEntry | None:
    if not _MEMORY["roots"]:
        return None
    return _MEMORY["entries"].get(_memory_key(path))


class memory_folder:
    """Context manager: meshes written under ``root`` stay in memory until it exits."""

    def __init__(self, root: str | Path):
        self.root = _memory_key(root)

    def __enter__(self):
        _MEMORY["roots"].append(self.root)
        return self

    def __exit__(self, *exc):
        _MEMORY["roots"].remove(self.root)
        prefix = self.root + os.sep
        for k in [k for k in _MEMORY["entries"] if k.startswith(prefix)]:
            del _MEMORY["entries"][k]
        return False

    def entry(self, path) -> MemoryEntry | None:
        return _MEMORY["entries"].get(_memory_key(path))

    def drop(self, path) -> None:
        """Forget an intermediate (and remove a file a plugin wrote there itself)."""
        _MEMORY["entries"].pop(_memory_key(path), None)
        try:
            os.unlink(path)
        except OSError:
            pass
