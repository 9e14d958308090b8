"""The plugin contract: everything a plugin declares, and what the framework does with it.

A plugin is a :class:`Plugin` object named by an entry point in the group
``cardiomesh.plugins`` (built-in commands register exactly like a third party's).  The
entry point's name is the command path with dots (``connect.surfaces`` becomes
``cardiomesh connect surfaces``).

=============  ======================================================================
field          what the framework does with it
=============  ======================================================================
path           the command path; must equal the entry point's name (checked on load)
summary        the one-line help in ``cardiomesh --help`` and its group's listing
command        the Typer command function (its docstring is the long ``--help``);
               registered wrapped by :func:`cardiomesh_cli.registry.command_function`
function       the plain Python function that does the work on in-memory meshes, or
               its ``"module:qualname"`` (imported only when resolved); ``cardiomesh
               plugins --json`` shows it as ``module:qualname``, and
               :func:`cardiomesh_cli.registry.resolve_function` gives it back
requires       ``{parameter: ("surface"|"volume"|"mesh", requirement, ...)}``: what each
               input file must be.  Enforced once, when the command loads that file
               (``options.load_surface/load_volume/load_mesh``): wrong kind or an unmet
               requirement is exit 2 naming the file
guarantees     ``{parameter: (requirement, ...)}``: what each output file is checked to
               be (always ``finite`` too), once, by ``options.save`` before writing;
               an unmet guarantee is exit 2 and no file
inputs         parameters that name input meshes (pipelines feed them ``@step``);
               default: the keys of ``requires``, or ``("input",)``
outputs        parameters that name output meshes; default: the keys of
               ``guarantees``, or ``("output",)``
group_help     one sentence for the command's group (``connect``, ``tag``...); the
               group's ``--help`` adds the list of its sub-commands from the registry
meta           anything else a plugin publishes; shown by ``cardiomesh plugins --json``
=============  ======================================================================

Requirement names are those of :data:`cardiomesh_cli.validate.ALL_REQUIREMENTS`.  A
command body may still pass ``require=`` to a load or save call for a check that depends
on the data (it is added to the declared ones, never replaces them).

A plugin that declares only ``path``, ``summary`` and ``command`` is valid (inputs
``input``, output ``output``, the default input checks).  The declaration is validated
when the plugin loads (:meth:`Plugin.validate`): a key of ``requires``/``guarantees``
that is not a parameter of ``command`` makes the plugin fail to load, reported by
``cardiomesh plugins`` like any other broken plugin.

Importing a plugin module must stay cheap: no open3d, igl, mmgpy, pytetwild, pyvista or
vtk at module level.  Import them inside the function that needs them.
"""

from __future__ import annotations

import contextvars
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

ENTRY_POINT_GROUP = "cardiomesh.plugins"

#: the kinds of mesh an input may be declared as (first word of a ``requires`` entry)
KINDS = ("surface", "volume", "mesh")
#: what an input is checked for when nothing is declared for it (``options.load_surface``)
DEFAULT_INPUT_REQUIREMENTS = ("finite", "no_degenerate")
#: what every volume mesh a command writes is checked to be (``guarantees`` of tetmesh,
#: refine, connect meshes); the same as ``cardiomesh_cli.validate.VOLUME_OUTPUT_REQUIREMENTS``
VOLUME_GUARANTEES = ("no_inverted", "no_degenerate", "conforming", "tagged")


@dataclass
class Plugin:
    path: str
    summary: str
    command: Callable[..., Any]
    function: Callable[..., Any] | str | None = None
    requires: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    guarantees: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    inputs: tuple[str, ...] | None = None
    outputs: tuple[str, ...] | None = None
    group_help: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.requires = {k: tuple(v) for k, v in dict(self.requires).items()}
        self.guarantees = {k: tuple(v) for k, v in dict(self.guarantees).items()}
        if self.inputs is None:
            self.inputs = tuple(self.requires) or ("input",)
        if self.outputs is None:
            self.outputs = tuple(self.guarantees) or ("output",)
        self.inputs, self.outputs = tuple(self.inputs), tuple(self.outputs)

    @property
    def parts(self) -> list[str]:
        return self.path.replace(" ", ".").split(".")

    @property
    def function_name(self) -> str | None:
        """``module:qualname`` of :attr:`function` (npe2's ``python_name``), or None."""
        fn = self.function
        if fn is None or isinstance(fn, str):
            return fn
        return f"{fn.__module__}:{fn.__qualname__}"

    def resolve_function(self) -> Callable[..., Any] | None:
        """The :attr:`function` itself; one given as ``"module:qualname"`` is imported now
        (so that declaring it costs no import when the plugin loads)."""
        fn = self.function
        if not isinstance(fn, str):
            return fn
        import importlib

        module, _, qualname = fn.partition(":")
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        return obj

    def input_kind(self, name: str) -> str | None:
        words = self.requires.get(name, ())
        return words[0] if words and words[0] in KINDS else None

    def input_requirements(self, name: str) -> tuple[str, ...] | None:
        """The declared checks of input ``name`` (None when nothing is declared for it)."""
        if name not in self.requires:
            return None
        return tuple(w for w in self.requires[name] if w not in KINDS)

    def validate(self) -> None:
        """Raise ValueError when the declaration contradicts itself or its command."""
        import inspect

        try:
            params = set(inspect.signature(self.command).parameters)
        except (TypeError, ValueError):
            params = None
        for what, names in (("requires", self.requires), ("guarantees", self.guarantees)):
            unknown = [n for n in names if params is not None and n not in params]
            if unknown:
                raise ValueError(f"{what} names {', '.join(unknown)}, not a parameter of the command")
        if isinstance(self.function, str) and not re.fullmatch(r"[\w.]+:[\w.]+", self.function):
            raise ValueError(f"function {self.function!r} is not 'module:qualname'")
        for name, words in self.requires.items():
            if not isinstance(words, tuple) or not all(isinstance(w, str) for w in words):
                raise ValueError(f"requires[{name!r}] must be a tuple of names")
            if name not in self.inputs:
                raise ValueError(f"requires names {name!r}, which is not among the inputs {self.inputs}")
            if any(w in KINDS for w in words[1:]):
                raise ValueError(f"requires[{name!r}]: the kind (surface, volume, mesh) comes first")
        for name in self.guarantees:
            if name not in self.outputs:
                raise ValueError(f"guarantees names {name!r}, which is not among the outputs {self.outputs}")


# ---------------------------------------------------------------- the contract at run time
#
# While a command runs (``registry.command_function``), the running plugin and the files
# its parameters name are known here, so that ``options.load_*`` and ``options.save``
# apply what the plugin declared for that file.  Outside a command (library calls) there
# is no active contract and the load/save functions check what their caller asks.


@dataclass
class ActiveContract:
    plugin: Plugin
    files: dict[str, str]  #: path (as given, and absolute) -> parameter name

    def param_of(self, path) -> str | None:
        if path is None:
            return None
        key = os.fspath(path)
        return self.files.get(key) or self.files.get(os.path.abspath(key))


_ACTIVE: contextvars.ContextVar[ActiveContract | None] = contextvars.ContextVar("cardiomesh_contract", default=None)


def activate(plugin: Plugin, arguments: Mapping[str, Any]):
    """Make ``plugin``'s contract the active one for a run with these arguments;
    returns the token for :func:`deactivate`."""
    files: dict[str, str] = {}
    for name in (*plugin.inputs, *plugin.outputs):
        value = arguments.get(name)
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if isinstance(v, (str, os.PathLike)) and os.fspath(v):
                files.setdefault(os.fspath(v), name)
                files.setdefault(os.path.abspath(os.fspath(v)), name)
    return _ACTIVE.set(ActiveContract(plugin, files))


def deactivate(token) -> None:
    _ACTIVE.reset(token)


def active() -> ActiveContract | None:
    return _ACTIVE.get()


def _merge(*groups) -> list[str]:
    out: list[str] = []
    for g in groups:
        for r in g or ():
            if r not in out:
                out.append(r)
    return out


def input_checks(path, asked=None, default=DEFAULT_INPUT_REQUIREMENTS) -> tuple[str | None, list[str]]:
    """(declared kind, checks) for loading ``path``: what the active plugin declares for
    the parameter that names it plus what the caller ``asked``; ``default`` when neither
    says anything."""
    ctx = active()
    name = ctx.param_of(path) if ctx is not None else None
    declared = ctx.plugin.input_requirements(name) if name is not None else None
    kind = ctx.plugin.input_kind(name) if name is not None else None
    if declared is None and asked is None:
        return kind, list(default)
    return kind, _merge(declared, asked)


def output_checks(path, asked=()) -> list[str]:
    """The checks of an output before it is written: ``finite``, what the active plugin
    guarantees for the parameter that names ``path``, and what the caller ``asked``."""
    ctx = active()
    name = ctx.param_of(path) if ctx is not None else None
    declared = ctx.plugin.guarantees.get(name, ()) if name is not None else ()
    return _merge(("finite",), declared, asked)
