"""Plugin discovery through Python entry points.

Built-in commands are found exactly like a third party's: by reading the
``cardiomesh.plugins`` entry-point group.  A plugin that fails to load is
recorded with its reason and never breaks the other commands.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from importlib import metadata

from .plugin import ENTRY_POINT_GROUP, Plugin, activate, deactivate


#: When set, the name of a file to which every successful run of a command appends its
#: path (dots), one line per run, from any process (in-process calls, subprocesses,
#: pipeline steps).  The test suite sets it to check that each command is really run.
RECORD_ENV = "CARDIOMESH_RECORD_COMMANDS"


@dataclass
class LoadedPlugin:
    name: str
    distribution: str
    version: str
    value: str
    plugin: Plugin | None = None
    error: str | None = None


def _entry_points():
    eps = metadata.entry_points(group=ENTRY_POINT_GROUP)
    # one entry per name; the first distribution found wins, deterministically
    seen: dict[str, metadata.EntryPoint] = {}
    for ep in sorted(eps, key=lambda e: (e.name, e.value)):
        seen.setdefault(ep.name, ep)
    return list(seen.values())


_DISTRIBUTIONS: dict = {}


def _name_version(dist) -> tuple[str, str]:
    """(name, version) of a distribution, its METADATA parsed once: ``dist.name`` and
    ``dist.version`` each parse the whole file with the email parser (70 parses, 0.1-0.2 s
    of every ``cardiomesh --help`` for 35 built-in commands)."""
    if dist is None:
        return "?", "?"
    key = (type(dist), str(getattr(dist, "_path", id(dist))))
    if key not in _DISTRIBUTIONS:
        meta = dist.metadata
        _DISTRIBUTIONS[key] = (meta["Name"], meta["Version"])
    return _DISTRIBUTIONS[key]


def _load(ep) -> LoadedPlugin:
    dist_name, dist_version = _name_version(getattr(ep, "dist", None))
    rec = LoadedPlugin(
        name=ep.name,
        distribution=dist_name,
        version=dist_version,
        value=ep.value,
    )
    try:
        obj = ep.load()
        if callable(obj) and not isinstance(obj, Plugin):
            obj = obj()
        if not isinstance(obj, Plugin):
            raise TypeError(f"entry point does not give a cardiomesh Plugin (got {type(obj).__name__})")
        if obj.path.replace(" ", ".") != ep.name:
            raise ValueError(f"entry point name {ep.name!r} does not match the plugin path {obj.path!r}")
        obj.validate()  # the declaration is checked against its command (plugin.py)
        rec.plugin = obj
    except Exception as exc:  # a broken plugin must not break the others
        rec.error = f"{type(exc).__name__}: {exc}".strip().splitlines()[0]
    return rec


def discover(prefix: str | None = None) -> list[LoadedPlugin]:
    """Load the plugins whose command path starts with ``prefix`` (all when None)."""
    out = []
    for ep in _entry_points():
        if prefix is not None and ep.name != prefix and not ep.name.startswith(prefix + "."):
            continue
        out.append(_load(ep))
    return out


def command_names() -> list[str]:
    """Every registered command path, without importing any plugin."""
    return [ep.name for ep in _entry_points()]


def get_plugin(path: str) -> Plugin:
    """The plugin registered at ``path`` (dots or spaces), loaded on demand."""
    from .errors import InputError

    key = path.replace(" ", ".")
    for rec in discover(key.split(".")[0]):
        if rec.name == key:
            if rec.plugin is None:
                raise InputError(f"plugin {key!r} failed to load: {rec.error}")
            return rec.plugin
    raise InputError(f"unknown command {path!r}", hint="valid: " + ", ".join(c.replace('.', ' ') for c in command_names()))


def _record(path: str) -> None:
    target = os.environ.get(RECORD_ENV)
    if target:
        # one short line in append mode: concurrent processes do not interleave
        with open(target, "a", encoding="utf-8") as fh:
            fh.write(path + "\n")


def command_function(plugin: Plugin):
    """The function the CLI and the pipeline runner register for ``plugin``: its command,
    noting each run that ends without an error in ``$CARDIOMESH_RECORD_COMMANDS``
    (``--help`` and usage errors never reach it).  While it runs, the plugin's contract
    is active (:func:`cardiomesh_cli.plugin.activate`): the load and save functions of
    :mod:`cardiomesh_cli.options` apply what it declares for each file."""
    fn = plugin.command
    path = ".".join(plugin.parts)

    @functools.wraps(fn)
    def command(*args, **kwargs):
        # the plugin's declared requirements and guarantees apply to the files it is given
        token = activate(plugin, kwargs)
        try:
            result = fn(*args, **kwargs)
        except BaseException as exc:
            if type(exc).__name__ == "Exit" and not getattr(exc, "exit_code", 1):
                _record(path)
            raise
        finally:
            deactivate(token)
        if not isinstance(result, int) or isinstance(result, bool) or result == 0:
            _record(path)
        return result

    return command


def resolve_function(name: str):
    """The callable named ``module:qualname`` (as ``cardiomesh plugins --json`` shows a
    plugin's ``function``), or the ``function`` of the plugin at a command path."""
    from .errors import InputError

    if ":" not in name:
        fn = get_plugin(name).resolve_function()
        if fn is None:
            raise InputError(f"plugin {name!r} declares no function")
        return fn
    try:
        return Plugin(path="-", summary="", command=resolve_function, function=name).resolve_function()
    except (ImportError, AttributeError) as exc:
        raise InputError(f"cannot resolve {name!r}: {exc}") from None


def group_help(records, group: tuple[str, ...]) -> tuple[str, str]:
    """(one-line summary, help) of a command group, from the plugins registered in it:
    the first ``group_help`` one of them declares (click lists the sub-commands)."""
    depth = len(group)
    members = [r.plugin for r in records if r.plugin is not None and tuple(r.plugin.parts[:depth]) == group
               and len(r.plugin.parts) > depth]
    said = next((p.group_help for p in sorted(members, key=lambda p: p.path) if p.group_help), None)
    summary = said or f"Commands in the {group[-1]!r} group (from plugins)."
    return summary, summary
