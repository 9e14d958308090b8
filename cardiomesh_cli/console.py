"""Console output: everything goes to stderr except results a script reads."""

from __future__ import annotations

import contextlib
import sys
import time

_state = {"quiet": False, "debug": False}
_console = None


def set_quiet(value: bool) -> None:
    _state["quiet"] = bool(value)


def set_debug(value: bool) -> None:
    _state["debug"] = bool(value)


def is_quiet() -> bool:
    return _state["quiet"]


def is_debug() -> bool:
    return _state["debug"]


def err_console():
    """The rich console on stderr (created lazily: rich costs import time)."""
    global _console
    if _console is None:
        from rich.console import Console

        _console = Console(stderr=True, highlight=False, soft_wrap=True)
    return _console


def out_console():
    from rich.console import Console

    return Console(highlight=False, soft_wrap=True)


def info(message: str) -> None:
    """A progress or status line on stderr; silenced by --quiet."""
    if not _state["quiet"]:
        err_console().print(message, markup=False)


def warn(message: str) -> None:
    """A warning on stderr; silenced by --quiet."""
    if not _state["quiet"]:
        err_console().print(f"warning: {message}", markup=False, style="yellow")


def error(message: str) -> None:
    """One error line on stderr; never silenced."""
    print(f"error: {message}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def step(description: str):
    """A named step: a spinner on an interactive terminal, a plain line in logs.

    Steps that finish in under a second print nothing on a terminal except the
    spinner; in logs (not a TTY) they print one line with the elapsed time.
    """
    if _state["quiet"]:
        yield
        return
    console = err_console()
    start = time.perf_counter()
    if console.is_terminal:
        with console.status(description):
            yield
    else:
        yield
    elapsed = time.perf_counter() - start
    if elapsed >= 1.0 or not console.is_terminal:
        console.print(f"{description} ({elapsed:.2f} s)", markup=False, style="dim")
