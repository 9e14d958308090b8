"""Progress on long steps: a live rich display on a terminal (stage, percentage,
elapsed time), one line per step in logs, nothing with --quiet."""

from __future__ import annotations

import io
import time

import pytest

from cardiomesh_cli import console


@pytest.fixture
def restore_console():
    saved, quiet = console._console, console.is_quiet()
    yield
    console._console = saved
    console.set_quiet(quiet)


def test_logs_get_one_line_per_step(restore_console, capsys):
    console._console = None
    console.set_quiet(False)
    with console.step("remeshing"):
        console.advance(0.5, "MMG pass 1/2")
        with console.step("repairing"):
            console.advance(0.2)
    err = capsys.readouterr().err.splitlines()
    assert [ln.split(" (")[0] for ln in err] == ["repairing", "remeshing"]
    assert all(ln.endswith(" s)") for ln in err)


def test_quiet_prints_nothing(restore_console, capsys):
    console._console = None
    console.set_quiet(True)
    with console.step("remeshing"):
        console.advance(0.5, "MMG")
    assert capsys.readouterr().err == ""


def test_advance_without_a_step_is_a_no_op():
    console.advance(0.3, "nothing runs")  # library code calls it freely


def test_terminal_shows_stage_percentage_and_elapsed(restore_console):
    from rich.console import Console

    buf = io.StringIO()
    console._console = Console(file=buf, force_terminal=True, width=120, highlight=False)
    console.set_quiet(False)
    with console.step("tetrahedral meshing"):
        with console.step("repairing the surface first"):
            console.advance(0.5, "orientation")
            time.sleep(0.35)  # rich refreshes the live line 10 times a second
    out = buf.getvalue()
    assert "tetrahedral meshing: repairing the surface first: orientation" in out
    assert "50%" in out
    assert "0:00:00" in out  # the elapsed-time column
