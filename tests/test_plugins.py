"""Plugin discovery: built-ins load like a third party's, a broken plugin breaks
nothing else, importing stays light, and every command is documented and really run
by the test suite (the session-end check in commandrecord.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import DATA, ROOT

THIRDPARTY = ROOT / "tests" / "thirdparty"
HEAVY = ("open3d", "igl", "mmgpy", "pytetwild", "pyvista", "vtk", "gmsh")


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """Install the third-party test packages into a private folder (not the venv)."""
    target = tmp_path_factory.mktemp("site")
    for pkg in ("cardiomesh-hello", "cardiomesh-broken"):
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                        "--target", str(target), str(THIRDPARTY / pkg)], check=True,
                       capture_output=True, cwd=tmp_path_factory.mktemp("build"))
    return target


def _run(args, plugin_path=None, **kw):
    env = dict(os.environ)
    if plugin_path is not None:
        env["PYTHONPATH"] = str(plugin_path) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "cardiomesh_cli", *map(str, args)], capture_output=True,
                          text=True, env=env, **kw)


def test_third_party_command_runs(plugin_path, tmp_path):
    out = tmp_path / "big.vtp"
    r = _run(["hello", "scale", DATA / "lv_ellipsoid_wall.vtp", "-o", out, "--factor", "3"], plugin_path)
    assert r.returncode == 0, r.stderr
    from cardiomesh_cli.io import read_mesh

    a, b = read_mesh(DATA / "lv_ellipsoid_wall.vtp"), read_mesh(out)
    assert (b.points == a.points * 3).all() and (b.tags == a.tags).all()


def test_plugins_lists_distribution_version_and_failures(plugin_path):
    r = _run(["plugins", "--json"], plugin_path)
    assert r.returncode == 0, r.stderr
    rows = {row["entry_point"]: row for row in json.loads(r.stdout)}
    assert rows["hello.scale"]["distribution"] == "cardiomesh-hello"
    assert rows["hello.scale"]["version"] == "0.3.1" and rows["hello.scale"]["status"] == "ok"
    assert rows["info"]["distribution"] == "cardiomesh" and rows["info"]["status"] == "ok"
    assert rows["broken.cmd"]["status"] == "failed"
    assert "not installed" in rows["broken.cmd"]["error"]
    # the broken plugin does not break another command; it is reported on stderr
    r = _run(["info", DATA / "lv_ellipsoid_wall.vtp", "--json", "--debug"], plugin_path)
    assert r.returncode == 0, r.stderr[-3000:]
    r = _run(["--help"], plugin_path)
    assert r.returncode == 0 and "hello" in r.stdout and "broken" in r.stderr


def test_builtins_register_through_entry_points():
    from importlib.metadata import entry_points

    names = {ep.name for ep in entry_points(group="cardiomesh.plugins") if ep.value.startswith("cardiomesh_plugins.")}
    for cmd in ("info", "convert", "check", "repair", "plugins"):
        assert cmd in names


def test_importing_core_and_plugins_stays_light():
    from cardiomesh_cli.registry import discover

    code = (
        "import sys, importlib\n"
        "import cardiomesh_cli, cardiomesh_cli.cli, cardiomesh_cli.options, cardiomesh_cli.io\n"
        "from cardiomesh_cli.registry import discover\n"
        "recs = discover(None)\n"
        "bad = [r.name for r in recs if r.plugin is None and r.value.startswith('cardiomesh_plugins')]\n"
        f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "print(heavy, bad)\n"
        "assert not heavy, heavy\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert discover(None)


def _all_commands():
    from cardiomesh_cli.registry import discover

    return [r for r in discover(None) if r.value.startswith("cardiomesh_plugins.")]


@pytest.mark.parametrize("rec", _all_commands(), ids=lambda r: r.name)
def test_every_command_shows_its_help(rec):
    """--help works in a fresh process (its texts are checked in test_docs.py)."""
    assert rec.plugin is not None, rec.error
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", *rec.plugin.parts, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "Usage" in r.stdout


def test_successful_command_runs_are_recorded(cli, tmp_path, monkeypatch):
    """$CARDIOMESH_RECORD_COMMANDS gets one line per successful run: in-process, in a
    subprocess and for each pipeline step; --help, usage errors and bad input are not runs."""
    from cardiomesh_cli.registry import RECORD_ENV

    record = tmp_path / "ran.txt"
    monkeypatch.setenv(RECORD_ENV, str(record))
    epi = tmp_path / "epi.vtp"
    assert cli("sample", "tube", "-o", epi).code == 0
    assert cli("info", "--help").code == 0
    assert cli("info", epi, "--no-such-option").code == 2
    assert cli("info", tmp_path / "missing.vtp").code == 2
    assert record.read_text().split() == ["sample"]
    r = _run(["info", epi, "--json"])
    assert r.returncode == 0, r.stderr
    (tmp_path / "p.yaml").write_text(
        f"name: t\nsteps:\n  - run: convert\n    in: {epi}\n    with: {{scale: 2}}\n"
        "  - run: tag constant\n    in: '@convert'\n    save: tagged.vtp\n")
    assert cli("run", tmp_path / "p.yaml", "-o", tmp_path / "out").code == 0
    assert record.read_text().split() == ["sample", "info", "convert", "tag.constant", "run"]


def test_a_session_that_never_runs_a_command_fails(tmp_path):
    """The meta-check of tests/commandrecord.py, on a small suite of its own: the whole suite
    ran and commands were never run, so the session fails and names them; a partial run
    (-k) is not checked."""
    import shutil

    from commandrecord import builtin_commands

    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(ROOT / "tests" / "commandrecord.py", suite)
    (suite / "conftest.py").write_text(
        "from pathlib import Path\n"
        "def pytest_configure(config):\n"
        "    from commandrecord import CommandRecord\n"
        "    config.pluginmanager.register(CommandRecord(config, Path(__file__).parent), 'record')\n")
    (suite / "test_some.py").write_text(
        "from cardiomesh_cli.cli import main\n"
        "def test_lists_samples():\n    assert main(['sample', '--list']) == 0\n"
        "def test_help_is_not_a_run():\n    assert main(['tetmesh', '--help']) == 0\n")
    env = {k: v for k, v in os.environ.items() if k != "CARDIOMESH_RECORD_COMMANDS"}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(suite)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=suite, env=env)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "2 passed" in r.stdout and "commands never run by a test" in r.stdout
    never = [line.strip() for line in r.stdout.splitlines() if line.startswith("  cardiomesh ")]
    assert never == ["cardiomesh " + c.replace(".", " ") for c in builtin_commands() if c != "sample"]
    r = subprocess.run(cmd + ["-k", "lists"], capture_output=True, text=True, cwd=suite, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "command-run check not made (tests were deselected)" in r.stdout
