"""The ``cardiomesh`` command: Typer app assembled from the plugin registry."""

from __future__ import annotations

import os
import sys
from typing import Annotated, Optional

import typer

from . import __version__, console, provenance
from .errors import CardiomeshError
from .registry import command_function, discover, group_help

GLOBAL_FLAGS = ("--debug", "--quiet", "-q")


def _version_callback(value: bool):
    if value:
        print(f"cardiomesh {__version__}")
        raise typer.Exit()


def _root_callback(
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors (also accepted after the command).")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show the full traceback of an internal error (also accepted after the command).")] = False,
    version: Annotated[Optional[bool], typer.Option("--version", callback=_version_callback, is_eager=True, help="Print the version and exit.")] = None,
    tag_names: Annotated[Optional[str], typer.Option("--tag-names", metavar="TAG=NAME,...", help="Name tags, e.g. 5=BASE,6=ENDO,7=EPI (also accepted after the command, by every command): the names apply to every input, tag options accept them, outputs write them (Gmsh $PhysicalNames, Abaqus sets, VTK/XDMF field data, sidecar) and info shows them. Names given here win over the file's.")] = None,
):
    """cardiomesh: turn segmented cardiac surfaces into tagged, simulation-ready meshes.

    Every command reads files and writes files; lengths are in the file's units
    (usually mm).  Exit codes: 0 success, 2 bad usage or bad input, 1 internal error.
    """
    if quiet:
        console.set_quiet(True)
    if debug:
        console.set_debug(True)


def _listed():  # pragma: no cover - never invoked: it stands for a command in the root listing
    raise RuntimeError("a listed command was invoked")


def build_app(argv: list[str] | None = None, records=None) -> typer.Typer:
    """Assemble the Typer app.  With a command in ``argv`` only its plugins load;
    ``records`` (from :func:`registry.discover`) replaces the discovery.  With an ``argv``
    that names no command (``cardiomesh``, ``cardiomesh --help``, ``--version``) nothing
    can run but the listing, so each command is registered by its summary alone: Typer
    then builds no parameters (evaluating every option's annotations of 35 commands was
    about a third of ``cardiomesh --help``)."""
    app = typer.Typer(
        name="cardiomesh", no_args_is_help=True, add_completion=False,
        pretty_exceptions_enable=False, rich_markup_mode=None,
        context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    )
    app.callback()(_root_callback)
    prefix = None
    words = [a for a in (argv or []) if not a.startswith("-")]
    if words:
        prefix = words[0]
    listing_only = argv is not None and not words
    if records is None:
        records = discover(prefix)
    if prefix is not None and not records:
        records = discover(None)  # unknown command: load all so click lists the choices
    groups: dict[tuple[str, ...], typer.Typer] = {(): app}
    failed = []
    for rec in records:
        if rec.plugin is None:
            failed.append(rec)
            continue
        parts = rec.plugin.parts
        parent = app
        for depth in range(1, len(parts)):
            key = tuple(parts[:depth])
            if key not in groups:
                short, text = group_help(records, key)  # declared by its plugins, listed from the registry
                sub = typer.Typer(no_args_is_help=True, rich_markup_mode=None, help=text, short_help=short)
                groups[tuple(parts[:depth - 1]) or ()].add_typer(sub, name=key[-1])
                groups[key] = sub
            parent = groups[key]
        if listing_only:
            parent.command(name=parts[-1], short_help=rec.plugin.summary)(_listed)
        else:
            parent.command(name=parts[-1], short_help=rec.plugin.summary)(command_function(rec.plugin))
    for rec in failed:
        console.warn(f"plugin {rec.name!r} from {rec.distribution} failed to load: {rec.error}")
    return app


def _split_global_flags(argv: list[str], options: dict | None = None) -> list[str]:
    """Accept --debug/--quiet (and ``--tag-names VALUE``, collected into ``options``)
    anywhere on the line, as users type them."""
    out = []
    seen_dashdash = False
    it = iter(argv)
    for a in it:
        if a == "--":
            seen_dashdash = True
        if not seen_dashdash and a in GLOBAL_FLAGS:
            (console.set_debug if a == "--debug" else console.set_quiet)(True)
            continue
        if not seen_dashdash and options is not None and (a == "--tag-names" or a.startswith("--tag-names=")):
            value = a.partition("=")[2] if "=" in a else next(it, None)
            if value is None:
                out.append(a)  # click reports the missing value
                continue
            options["tag_names"] = value
            continue
        out.append(a)
    return out


def usage_line(exc) -> str:
    """A click usage error as one line (click prints Usage/Try/Error on three):
    the command, what is wrong, where to look."""
    msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
    msg = " ".join(str(msg).split())
    ctx = getattr(exc, "ctx", None)
    where = getattr(ctx, "command_path", None) if ctx is not None else None
    if where:
        return f"{where}: {msg} (see '{where} --help')"
    return msg


_SLOW = object()
_PATTERNS: list = []


def _patterns():
    """(decimal float, decimal int) as plain ASCII text: what pydantic and Python read alike."""
    if not _PATTERNS:
        import re

        _PATTERNS.extend((re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"),
                          re.compile(r"[+-]?[0-9]+")))
    return _PATTERNS


class _FastCoercion:
    """Typer (0.26+) coerces every option value through a pydantic ``TypeAdapter``: it
    imports pydantic (~45 ms) and builds one adapter per parameter of the command
    (~1-3 ms each), 0.05-0.08 s of every command whose work takes less.  For the plain
    values commands take (a ``str``, a decimal ``float`` or ``int`` within its range,
    a ``Path``, a list of strings) the result is known without pydantic: this runtime parameter gives
    it, and hands anything else (``" 2 "``, ``1_000``, ``inf``, non-UTF-8 text, a value
    of another type) to the adapter Typer would have used, built on first need, so
    results and error messages stay Typer's.  tests/test_cli_fastcoercion.py compares
    both on random values."""

    __slots__ = ("kind", "descriptor", "path_type", "slow")

    def __init__(self, kind: str, descriptor, path_type=None):
        self.kind = kind
        self.descriptor = descriptor
        self.path_type = path_type
        self.slow = None

    def coerce(self, value, param, ctx):
        multi = param.multiple or param.nargs == -1
        if value is None:
            return () if multi else None
        out = self._fast(value, param, ctx)
        if out is _SLOW:
            if self.slow is None:
                from typer._coercion import build_runtime_param

                self.slow = build_runtime_param(self.descriptor)
            return self.slow.coerce(value, param=param, ctx=ctx)
        return out

    @staticmethod
    def _text(value) -> bool:
        if type(value) is not str:
            return False
        try:
            value.encode("utf-8")  # no lone surrogates (undecodable argv bytes)
        except UnicodeEncodeError:
            return False
        return True

    def _fast(self, value, param, ctx):
        kind = self.kind
        if kind == "str":
            return value if self._text(value) else _SLOW
        if kind == "bool":  # an Optional[bool] left at None comes here (a plain flag does not)
            return value if type(value) is bool else _SLOW
        if kind == "strs":
            if isinstance(value, (list, tuple)) and all(self._text(v) for v in value):
                return list(value)
            return _SLOW
        if kind in ("float", "int"):
            number = _SLOW
            if type(value) is int:
                number = float(value) if kind == "float" else value
            elif kind == "float" and type(value) is float:
                number = value
            elif self._text(value) and len(value) < 40 and _patterns()[kind == "int"].fullmatch(value):
                number = float(value) if kind == "float" else int(value)
            if number is not _SLOW:
                info = self.descriptor.parameter_info
                lo, hi = getattr(info, "min", None), getattr(info, "max", None)
                if (lo is not None and not number >= lo) or (hi is not None and not number <= hi):
                    return _SLOW  # out of range: Typer's message
            return number
        if kind == "path":
            if not (self._text(value) and value and "\x00" not in value):
                return _SLOW
            from typer._param_types import coerce_cli_path

            # checked as text (messages name the value as typed), then made a Path as
            # pydantic makes it
            rv = coerce_cli_path(value, self.descriptor.parameter_info, path_type=None, param=param, ctx=ctx)
            return rv if isinstance(rv, self.path_type) else self.path_type(rv)
        return _SLOW  # "absent" (any value given), and pragma: no cover


def _fast_kind(param):
    """(kind, path type) of a Typer parameter :class:`_FastCoercion` can take, or None."""
    from pathlib import Path
    from typing import get_args, get_origin

    td = getattr(param, "type_descriptor", None)
    if td is None or not hasattr(param, "_runtime_param") or param._runtime_param is not None:
        return None
    info = td.parameter_info
    if (td.file_annotation is not None or getattr(info, "parser", None) is not None
            or getattr(info, "click_type", None) is not None):
        return None
    ann = td.validation_annotation
    if get_origin(ann) is list and get_args(ann) == (str,):
        return ("strs", None) if param.multiple and param.nargs == 1 else None
    if param.multiple or param.nargs != 1:
        return _absent(param)
    if ann in (int, float):
        return None if getattr(info, "clamp", False) else (ann.__name__, None)
    if ann in (str, bool):
        return (ann.__name__, None)
    if isinstance(ann, type) and issubclass(ann, Path):
        path_type = getattr(info, "path_type", None) or ann
        return ("path", path_type) if isinstance(path_type, type) and issubclass(path_type, Path) else None
    return _absent(param)


def _absent(param):
    """Anything else (a tuple of numbers, an enum...) not repeated: the fast path only for
    an option left out (its None), the adapter Typer would use (built on first need) for
    every value given."""
    return ("absent", None) if param.default is None and not param.multiple and param.nargs != -1 else None


def fast_coercion(cmd):
    """Give every parameter of ``cmd`` (walked recursively) that takes a plain value a
    :class:`_FastCoercion`; returns ``cmd``.  Does nothing on a Typer without the
    lazily-built runtime parameters it replaces."""
    try:  # the Typer internals the fast path hands over to
        from typer._coercion import build_runtime_param  # noqa: F401
        from typer._param_types import coerce_cli_path  # noqa: F401
    except ImportError:  # an older or newer Typer: its own coercion for everything
        return cmd
    subs = getattr(cmd, "commands", None)
    if isinstance(subs, dict):
        for sub in subs.values():
            fast_coercion(sub)
    for param in getattr(cmd, "params", []):
        _make_fast(param)
    original = getattr(cmd, "get_help_option", None)
    if callable(original):  # --help is made on first use, per command

        def get_help_option(ctx):
            option = original(ctx)
            if option is not None:
                _make_fast(option)
            return option

        cmd.get_help_option = get_help_option
    return cmd


def _make_fast(param) -> None:
    try:
        kind = _fast_kind(param)
    except Exception:  # an unexpected Typer: leave the parameter to it
        kind = None
    if kind is not None:
        param._runtime_param = _FastCoercion(kind[0], param.type_descriptor, kind[1])


def main(argv: list[str] | None = None) -> int:
    from .clickcompat import exception_classes

    exit_exc = exception_classes("Exit")
    click_exc = exception_classes("ClickException")
    abort_exc = exception_classes("Abort")
    argv = list(sys.argv[1:] if argv is None else argv)
    console.set_quiet(False)
    console.set_debug(False)
    try:  # in logs, long steps say they are still running (CARDIOMESH_HEARTBEAT seconds; 0 = never)
        console.set_heartbeat(float(os.environ.get("CARDIOMESH_HEARTBEAT", console.HEARTBEAT_SECONDS)))
    except ValueError:
        console.set_heartbeat(console.HEARTBEAT_SECONDS)
    global_options: dict = {}
    argv = _split_global_flags(argv, global_options)
    # --tag-names changes what is written: the provenance records it
    provenance.set_invocation(argv + (["--tag-names", global_options["tag_names"]] if "tag_names" in global_options else []))
    try:
        import typer.main

        from .io import tagnames
        from .values import harden

        tagnames.reset(tagnames.parse_tag_names(global_options.get("tag_names")))
        # the value checks every option gets by its type (finite floats, int32, ...)
        command = fast_coercion(harden(typer.main.get_command(build_app(argv))))
        result = command.main(args=argv, prog_name="cardiomesh", standalone_mode=False)
        return int(result) if isinstance(result, int) else 0
    except exit_exc as exc:
        return int(exc.exit_code or 0)
    except click_exc as exc:
        console.error(usage_line(exc))
        return int(getattr(exc, 'exit_code', 2) or 2)
    except abort_exc:
        console.error("aborted")
        return 130
    except CardiomeshError as exc:
        if console.is_debug():
            import traceback

            traceback.print_exc()
        console.error(exc.one_line())
        return exc.exit_code
    except KeyboardInterrupt:
        console.error("interrupted")
        return 130
    except MemoryError:
        console.error("out of memory (try a coarser size or a smaller input)")
        return 1
    except Exception as exc:  # internal error: one line, --debug for the traceback
        if console.is_debug():
            import traceback

            traceback.print_exc()
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
        console.error(f"internal error: {msg} (run again with --debug for the traceback)")
        return 1
    finally:
        from .io import tagnames

        tagnames.reset({})  # names of this command do not leak into library calls after it


def run() -> None:
    """The console entry point.  Ends with ``os._exit`` once every file is written and the
    streams are flushed: interpreter shutdown (module teardown of numpy, scipy, VTK, igl…)
    took 0.1–0.15 s of every command and does nothing a finished command needs.  ``atexit``
    handlers do not run (nothing in cardiomesh registers one; under ``coverage`` or a
    profiler, call :func:`main` instead)."""
    import os

    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)
