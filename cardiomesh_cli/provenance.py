"""Provenance: what made an output (version, command and options, input hashes).

Written into the file's own metadata where the format has a place for it (VTK
field data, Gmsh/Medit header comments) and in a sidecar ``OUT.json``.  No
timestamps: identical input and options give byte-identical output.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

_state: dict = {"argv": None, "step": None}
_hash_cache: dict[tuple[str, float, int], str] = {}


def set_invocation(argv: list[str]) -> None:
    _state["argv"] = list(argv)


def set_step(step: dict | None) -> None:
    """Pipelines name the step (and its options) that is writing.  A new step is a new
    command: the tag names of the meshes the previous step read are forgotten."""
    _state["step"] = step
    if step is not None:
        from .io.tagnames import reset_loaded

        reset_loaded()


def file_sha256(path: str | Path) -> str:
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime, st.st_size)
    if key not in _hash_cache:
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _hash_cache[key] = h.hexdigest()
    return _hash_cache[key]


#: what the output path becomes in the recorded command
OUTPUT_PLACEHOLDER = "OUTPUT"


def _resolved(p) -> str | None:
    try:
        return str(Path(p).resolve())
    except (OSError, RuntimeError, ValueError):
        return None


def normalised_command(argv: list[str], inputs, output=None) -> list[str]:
    """The command line with every input path as its file name and the output as
    OUTPUT: the recorded bytes do not depend on the folders involved, nor on the
    output's name (the sidecar's ``files`` names it)."""
    names = {}
    for p in inputs or []:
        r = _resolved(p)
        if r is not None:
            names[r] = Path(p).name
    out = _resolved(output) if output is not None else None

    def norm(token: str) -> str:
        if not token or token.startswith("-"):
            return token
        r = _resolved(token)
        if r is None:
            return token
        if out is not None and r == out:
            return OUTPUT_PLACEHOLDER
        return names.get(r, token)

    tokens: list[str] = []
    for a in map(str, argv):  # --flag=VALUE is the same as --flag VALUE
        tokens += a.split("=", 1) if a.startswith("--") and "=" in a else [a]
    tokens = [norm(t) for t in tokens]
    for i in range(len(tokens) - 1):  # --output OUT is -o OUT
        if tokens[i] == "--output" and tokens[i + 1] == OUTPUT_PLACEHOLDER:
            tokens[i] = "-o"
    return tokens


def record(inputs: list[str | Path] | None = None, extra: dict | None = None, output=None) -> dict:
    from . import __version__

    rec: dict = {"tool": "cardiomesh", "version": __version__}
    if _state["step"] is not None:
        rec["step"] = _state["step"]
    elif _state["argv"] is not None:
        rec["command"] = ["cardiomesh", *normalised_command(_state["argv"], inputs, output)]
    ins = []
    for p in inputs or []:
        p = Path(p)
        if p.is_file():
            ins.append({"path": p.name, "sha256": file_sha256(p)})
    rec["inputs"] = ins
    if extra:
        rec.update(extra)
    return rec


def dumps(rec: dict) -> str:
    return json.dumps(rec, sort_keys=True, separators=(",", ":"))
