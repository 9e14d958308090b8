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


def _chatty(n):
    """What a C library does in the forked child: lines on file descriptor 1."""
    import os

    for k in range(n):
        os.write(1, f"Info    : [{10 * k:3d}%] stage {k}\n".encode())
    return n * 2


def test_a_forked_childs_output_lines_reach_the_parent_as_they_come():
    """run_isolated(on_output=...) hands each line the child writes to its stdout
    (C level: fd 1) to the parent, and still returns the child's result."""
    from cardiomesh_cli.kernels.parallel import run_isolated

    lines = []
    assert run_isolated(_chatty, 500, on_output=lines.append) == 1000
    assert len(lines) == 500 and lines[0] == "Info    : [  0%] stage 0" and lines[-1].endswith("stage 499")
    # a failing callback does not fail the work
    assert run_isolated(_chatty, 3, on_output=lambda line: 1 / 0) == 6


def test_tetmesh_shows_gmshs_stages_on_a_terminal(restore_console):
    """On a terminal the tetmesh step's live line names gmsh's stages (relayed from the
    forked child); the mesh is the one a log run makes, bit for bit."""
    import numpy as np
    from rich.console import Console

    from cardiomesh_cli.algorithms.tetrahedral_meshing import conforming_tetmesh, gmsh_stage
    from cardiomesh_cli.samples import generate

    assert gmsh_stage("Info    : [ 40%] Meshing surface 3...") == "[ 40%] Meshing surface 3"
    assert gmsh_stage("Warning : something") is None and gmsh_stage("") is None
    s = generate("lv-wall")
    console._console = None
    quiet = conforming_tetmesh(s, 2.5)
    buf = io.StringIO()
    console._console = Console(file=buf, force_terminal=True, width=160, highlight=False)
    console.set_quiet(False)
    with console.step("tetrahedral meshing"):
        live = conforming_tetmesh(s, 2.5)
        time.sleep(0.2)
    assert "tetrahedral meshing: gmsh: " in buf.getvalue()
    assert np.array_equal(live.points, quiet.points) and np.array_equal(live.cells, quiet.cells)


def test_logs_hear_from_a_long_step_while_it_runs(restore_console, capsys):
    """In a log a long step says it is still running, with its stage and percentage, every
    heartbeat (SIGALRM), also while this process waits for a forked child; the handler
    and timer are put back after the step; nothing with --quiet, nothing when off."""
    import signal

    from cardiomesh_cli.kernels.parallel import run_isolated

    console._console = None
    console.set_quiet(False)
    before = signal.getsignal(signal.SIGALRM)
    try:
        console.set_heartbeat(0.05)
        with console.step("tetrahedral meshing"):
            console.advance(0.4, "fTetWild")
            run_isolated(time.sleep, 0.3)   # the parent waits in a read on the child's pipe
        err = capsys.readouterr().err.splitlines()
        beats = [ln for ln in err if ln.startswith("… ")]
        assert beats and all("tetrahedral meshing: fTetWild [40%] (running for " in ln for ln in beats)
        assert err[-1].startswith("tetrahedral meshing (")
        assert signal.getsignal(signal.SIGALRM) == before
        assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
        console.set_quiet(True)
        with console.step("quiet"):
            time.sleep(0.15)
        console.set_quiet(False)
        console.set_heartbeat(0)
        with console.step("off"):
            time.sleep(0.15)
        assert not [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("… ")]
    finally:
        console.set_heartbeat(0)


def test_cli_sets_the_heartbeat_from_the_environment(cli, monkeypatch, tmp_path):
    monkeypatch.setenv("CARDIOMESH_HEARTBEAT", "0")
    r = cli("sample", "lv-wall", "-o", tmp_path / "w.vtp")
    assert r.code == 0 and console._state["heartbeat"] == 0
    monkeypatch.setenv("CARDIOMESH_HEARTBEAT", "not a number")
    r = cli("sample", "lv-wall", "-o", tmp_path / "w2.vtp")
    assert r.code == 0 and console._state["heartbeat"] == console.HEARTBEAT_SECONDS
    console.set_heartbeat(0)
