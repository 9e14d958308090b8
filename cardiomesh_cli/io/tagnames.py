"""Tag names (BASE, ENDO, EPI, ...): a table ``{tag: name}`` that travels with a mesh.

In memory the table is ``mesh.field_data[TAG_NAMES_KEY]`` (a dict int -> str).  In
files it is written in each format's own way: Gmsh ``$PhysicalNames``, Abaqus set
names, and elsewhere meshio's convention for named tags, one field-data entry per
name holding ``[tag, dim]`` (VTK field arrays, the XDMF ``Information`` element) —
the form meshio itself reads from and writes to ``$PhysicalNames``, so a meshio
conversion keeps the names too.

A command run from the CLI also sees the names given with ``--tag-names`` and the
names of every mesh it has read (:func:`note_loaded`): tag options accept those
names (:func:`resolve`), and what the command writes carries the names of the tags
it holds (:func:`names_for_output`).  Names follow tag numbers: a tag keeps its
name through every command that keeps its number.
"""

from __future__ import annotations

import re

from ..errors import InputError

TAG_NAMES_KEY = "cardiomesh_tag_names"
#: field-data names that are never tag names
RESERVED = {"cardiomesh_provenance", TAG_NAMES_KEY}
_BAD_CHARS = re.compile(r"[,=\"'\n\r\t]")

_state: dict = {"option": {}, "loaded": {}}


def check_name(name: str, where: str = "--tag-names") -> str:
    name = str(name).strip()
    if not name:
        raise InputError(f"{where}: empty tag name")
    if _BAD_CHARS.search(name):
        raise InputError(f"{where}: tag name {name!r} may not contain commas, '=', quotes or line breaks")
    if re.fullmatch(r"[+-]?\d+", name):
        raise InputError(f"{where}: tag name {name!r} is a number", hint="a name starts with a letter, e.g. 5=BASE")
    if name in RESERVED:
        raise InputError(f"{where}: {name!r} is reserved")
    return name


def parse_tag_names(text: str | None) -> dict[int, str]:
    """``'5=BASE,6=ENDO'`` -> ``{5: 'BASE', 6: 'ENDO'}``, with a clear error otherwise."""
    out: dict[int, str] = {}
    if text is None or not str(text).strip():
        return out
    for part in str(text).replace(";", ",").split(","):
        part = part.strip()
        if not part:
            continue
        tag, sep, name = part.partition("=")
        if not sep:
            raise InputError(f"--tag-names: {part!r} is not TAG=NAME", hint="e.g. --tag-names 5=BASE,6=ENDO,7=EPI")
        try:
            t = int(tag.strip())
        except ValueError:
            raise InputError(f"--tag-names: {tag.strip()!r} is not an integer tag", hint="e.g. --tag-names 5=BASE") from None
        if t in out:
            raise InputError(f"--tag-names: tag {t} is named twice")
        out[t] = check_name(name)
    _check_unique(out, "--tag-names")
    return out


def _check_unique(names: dict[int, str], where) -> None:
    seen: dict[str, int] = {}
    for t, n in sorted(names.items()):
        if n in seen:
            raise InputError(f"{where}: tag name {n!r} is given to tags {seen[n]} and {t}")
        seen[n] = t


# ---------------------------------------------------------------- per-command state


def reset(option: dict[int, str] | None = None) -> None:
    """A command starts: forget the names of meshes read before (and set --tag-names)."""
    _state["loaded"] = {}
    if option is not None:
        _state["option"] = dict(option)


def reset_loaded() -> None:
    _state["loaded"] = {}


def option_names() -> dict[int, str]:
    return dict(_state["option"])


def note_loaded(mesh, path=None) -> None:
    """After reading an input: apply --tag-names to it and remember its names."""
    names = dict(get(mesh))
    names.update(_state["option"])
    if names:
        _check_unique(names, str(path) if path is not None else "tag names")
        set_names(mesh, names)
    for t, n in names.items():
        _state["loaded"].setdefault(t, n)


def known_names() -> dict[int, str]:
    """Names the current command knows: --tag-names over those of the meshes read."""
    out = dict(_state["loaded"])
    out.update(_state["option"])
    return out


def resolve(token: str, names: dict[int, str] | None = None) -> int | None:
    """The tag a name stands for (exact, else case-insensitive when unambiguous)."""
    names = known_names() if names is None else names
    hits = [t for t, n in names.items() if n == token]
    if not hits:
        low = token.lower()
        hits = [t for t, n in names.items() if n.lower() == low]
    return hits[0] if len(hits) == 1 else None


# ---------------------------------------------------------------- on a mesh


def get(mesh) -> dict[int, str]:
    return dict(getattr(mesh, "field_data", {}).get(TAG_NAMES_KEY) or {})


def set_names(mesh, names: dict[int, str]) -> None:
    if names:
        mesh.field_data[TAG_NAMES_KEY] = {int(t): str(n) for t, n in sorted(names.items())}
    else:
        mesh.field_data.pop(TAG_NAMES_KEY, None)


def tag_dims(mesh) -> dict[int, int]:
    """{tag: topological dimension of the cells carrying it} (3 wins over 2)."""
    import numpy as np
    from ..mesh import Surface

    from ..kernels.topology import unique_sorted   # by one sort (np.unique hashes: ~2x slower)

    out: dict[int, int] = {}
    if isinstance(mesh, Surface):
        if mesh.tags is not None:
            out = {int(t): 2 for t in unique_sorted(np.asarray(mesh.tags))}
        return out
    if mesh.face_tags is not None and mesh.n_faces:
        out.update({int(t): 2 for t in unique_sorted(np.asarray(mesh.face_tags))})
    if mesh.volume_tags is not None:
        out.update({int(t): 3 for t in unique_sorted(np.asarray(mesh.volume_tags))})
    return out


def present_names(mesh, names: dict[int, str] | None = None) -> dict[int, str]:
    """The names of the tags the mesh holds."""
    names = get(mesh) if names is None else names
    if not names:
        return {}
    dims = tag_dims(mesh)
    return {t: n for t, n in sorted(names.items()) if t in dims}


def names_for_output(mesh) -> dict[int, str]:
    """What a CLI output carries: the mesh's names over those of the inputs, under
    --tag-names, for the tags it holds."""
    names = dict(_state["loaded"])
    names.update(get(mesh))
    names.update(_state["option"])
    return present_names(mesh, names)


def to_field_data(mesh, names: dict[int, str] | None = None) -> dict[str, np.ndarray]:
    """meshio's convention: ``{name: array([tag, dim])}`` for the tags present."""
    import numpy as np
    names = get(mesh) if names is None else names
    if not names:   # no names: no tags to list (at 1M triangles their unique cost 0.02 s)
        return {}
    dims = tag_dims(mesh)
    return {n: np.array([t, dims[t]], np.int32) for t, n in sorted(names.items()) if t in dims}


def from_field_data(field_data: dict | None) -> dict[int, str]:
    """Read meshio-convention entries (``name: [tag, dim]``, integer, dim 0-3)."""
    import numpy as np
    out: dict[int, str] = {}
    for k, v in (field_data or {}).items():
        if isinstance(v, str) or k in RESERVED or k.startswith("_"):
            continue
        a = np.asarray(v)
        if a.dtype.kind not in "iu" or a.size != 2:
            continue
        t, d = (int(x) for x in a.ravel())
        if 0 <= d <= 3 and t not in out:
            out[t] = str(k)
    return out
