"""What a pipeline needs to know of a registered command: its click command, which
parameters are arguments, flags and file paths, and the long option names."""

from __future__ import annotations

import os
from pathlib import Path

def click_command(plugin):
    """The click command of one plugin, parsed exactly as on the command line."""
    import typer
    import typer.main

    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
    from ..registry import command_function
    from ..values import harden

    app.command(name=plugin.parts[-1])(command_function(plugin))
    return harden(typer.main.get_command(app))


def is_argument(prm) -> bool:
    return getattr(prm, "param_type_name", "") == "argument"


def bare_type(prm):
    try:
        bt = prm.bare_type() if callable(getattr(prm, "bare_type", None)) else None
    except Exception:
        bt = None
    if bt is None:
        bt = getattr(prm, "type", None)
    return bt


def is_path_param(prm, plugin) -> bool:
    if prm.name in plugin.inputs:
        return True
    bt = bare_type(prm)
    if bt is Path or (isinstance(bt, type) and issubclass(bt, os.PathLike)):
        return True
    return type(bt).__name__ == "Path"  # plain click.Path


def looks_like_file(value: str) -> bool:
    """A positional value typed as plain text that names a file (a mesh extension or
    a folder part), e.g. the inputs of a command that declares them as str."""
    from ..io.formats import all_extensions

    return os.sep in value or Path(value).suffix.lower() in all_extensions()


def is_flag(prm) -> bool:
    return bool(getattr(prm, "is_flag", False)) and not getattr(prm, "count", False)


def long_name(prm) -> str:
    longs = [o for o in prm.opts if o.startswith("--")]
    return (longs[0] if longs else prm.opts[0]).lstrip("-")


def option_names(cmd) -> list[str]:
    """The options a step may set: long names of the command's options (not the outputs)."""
    return sorted(long_name(p) for p in cmd.params if not is_argument(p) and p.name != "help")


def find_param(cmd, key: str):
    want = key.lstrip("-")
    for p in cmd.params:
        if is_argument(p):
            continue
        names = {o.lstrip("-") for o in list(p.opts) + list(p.secondary_opts)}
        if want in names or want.replace("_", "-") in names or p.name == want.replace("-", "_"):
            return p
    return None
