"""Console output: everything goes to stderr except results a script reads."""

from __future__ import annotations

import contextlib
import os
import sys
import time

_state = {"quiet": False, "debug": False, "heartbeat": 0.0}
_console = None

#: in logs (not a terminal), a step still running after this many seconds says so, and
#: again every as many seconds, with its stage (a cluster log should not sit silent for
#: minutes while fTetWild or gmsh runs)
HEARTBEAT_SECONDS = 30.0


def set_heartbeat(seconds: float) -> None:
    """Status lines every ``seconds`` for long steps in logs (0: none).  The command line
    sets it (SIGALRM, main thread only); library use (a notebook) leaves it off."""
    _state["heartbeat"] = max(float(seconds), 0.0)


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


def _plain() -> bool:
    """True when stderr is no terminal (a log, a pipe, a test's capture) and no rich
    console was made or given: rich would write the text unstyled and unwrapped, so a
    plain ``print`` writes it without importing rich (~35 ms CPU of every command that
    says what it wrote)."""
    if _console is not None or os.environ.get("FORCE_COLOR") or os.environ.get("TTY_COMPATIBLE") == "1" \
            or "IPython" in sys.modules:
        return False
    try:
        return not sys.stderr.isatty()
    except (AttributeError, ValueError):  # no stderr, or a closed one: let rich decide
        return False


def info(message: str) -> None:
    """A progress or status line on stderr; silenced by --quiet."""
    if not _state["quiet"]:
        if _plain():
            print(message, file=sys.stderr, flush=True)
        else:
            err_console().print(message, markup=False)


def warn(message: str) -> None:
    """A warning on stderr; silenced by --quiet."""
    if not _state["quiet"]:
        if _plain():
            print(f"warning: {message}", file=sys.stderr, flush=True)
        else:
            err_console().print(f"warning: {message}", markup=False, style="yellow")


def error(message: str) -> None:
    """One error line on stderr; never silenced."""
    print(f"error: {message}", file=sys.stderr, flush=True)


class _Step:
    """The running step: its rich task (on a terminal) and the stage text."""

    def __init__(self, description: str, progress=None, task=None):
        self.description = description
        self.progress = progress
        self.task = task
        self.fraction: float | None = None
        self.stage: str | None = None

    def update(self, fraction: float | None = None, stage: str | None = None) -> None:
        if fraction is not None:
            self.fraction = min(max(float(fraction), 0.0), 1.0)
        if stage is not None:
            self.stage = stage
        if self.progress is not None:
            text = self.description + (f": {self.stage}" if self.stage else "")
            if self.fraction is None:
                self.progress.update(self.task, description=text)
            else:
                self.progress.update(self.task, description=text, total=1.0, completed=self.fraction)


_steps: list[_Step] = []


def live() -> bool:
    """True when a step shows a live line (a terminal): only then is it worth asking a
    library for its stage messages (:func:`advance` is cheap either way)."""
    return bool(_steps) and _steps[-1].progress is not None


def advance(fraction: float | None = None, stage: str | None = None) -> None:
    """Report progress of the innermost running :func:`step` (a fraction in [0, 1]
    and/or the name of the stage it is in); a no-op when no step runs, so library
    code may call it freely."""
    if _steps:
        _steps[-1].update(fraction, stage)


def _start_heartbeat(st: _Step, start: float):
    """In logs, a line every ``HEARTBEAT_SECONDS`` while the outermost step runs (SIGALRM;
    the handler runs between Python bytecodes, e.g. while this process waits for a
    forked gmsh).  Returns the function that stops it, or None."""
    period = _state["heartbeat"]
    if not period or _state["quiet"]:
        return None
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        return None

    def beat(signum, frame):
        inner = _steps[-1] if _steps else st
        text = inner.description if inner is st else f"{st.description}: {inner.description}"
        if inner.stage:
            text += f": {inner.stage}"
        if inner.fraction is not None:
            text += f" [{100 * inner.fraction:.0f}%]"
        print(f"… {text} (running for {time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)

    try:
        previous = signal.signal(signal.SIGALRM, beat)
    except ValueError:  # not the main thread of the main interpreter
        return None
    signal.setitimer(signal.ITIMER_REAL, period, period)

    def stop():
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous if previous is not None else signal.SIG_DFL)

    return stop


@contextlib.contextmanager
def step(description: str):
    """A named step of a command, on stderr.

    On an interactive terminal: a live line with a spinner, the step's name and
    current stage, a bar and percentage once the step reports a fraction
    (:func:`advance`) and the elapsed time; a step that took a second or more
    leaves one line with its time.  In logs (not a TTY): one line per step with
    the elapsed time.  Nothing with --quiet.  Steps nest (the innermost one
    receives :func:`advance`).
    """
    if _state["quiet"]:
        yield _Step(description)
        return
    console = None if _plain() else err_console()
    start = time.perf_counter()
    if console is not None and console.is_terminal and not _steps:
        from rich.progress import BarColumn, Progress, SpinnerColumn, TaskProgressColumn, TextColumn, TimeElapsedColumn

        with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                      TaskProgressColumn(), TimeElapsedColumn(), console=console, transient=True) as progress:
            st = _Step(description, progress, progress.add_task(description, total=None))
            _steps.append(st)
            try:
                yield st
            finally:
                _steps.pop()
    else:
        parent = _steps[-1] if _steps and _steps[-1].progress is not None else None
        st = _Step(description)
        if parent is not None:  # a nested step on a terminal shows as the parent's stage
            parent.update(stage=description)
            st = _Step(description, parent.progress, parent.task)
            st.description = parent.description + ": " + description
        _steps.append(st)
        beat = _start_heartbeat(st, start) if parent is None and len(_steps) == 1 else None
        try:
            yield st
        finally:
            _steps.pop()
            if beat is not None:
                beat()
        if parent is not None:
            return
    elapsed = time.perf_counter() - start
    if console is None:
        print(f"{description} ({elapsed:.2f} s)", file=sys.stderr, flush=True)
    elif elapsed >= 1.0 or not console.is_terminal:
        console.print(f"{description} ({elapsed:.2f} s)", markup=False, style="dim")
