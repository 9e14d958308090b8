"""Plugin discovery: built-ins load like a third party's, a broken plugin breaks
nothing else, importing stays light, and every command is tested and documented."""

from __future__ import annotations

import json
import os
import re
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
    r = _run(["info", DATA / "lv_ellipsoid_wall.vtp", "--json"], plugin_path)
    assert r.returncode == 0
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
def test_every_command_has_help_and_described_options(rec):
    import typer
    from typer.main import get_command

    assert rec.plugin is not None, rec.error
    app = typer.Typer()
    app.command(name=rec.plugin.parts[-1])(rec.plugin.command)
    app.command(name="_other")(lambda: None)
    cmd = get_command(app).commands[rec.plugin.parts[-1]]
    assert (cmd.help or "").strip(), f"{rec.name}: no help text"
    for p in cmd.params:
        if p.param_type_name == "option":
            assert (p.help or "").strip(), f"{rec.name}: option {p.opts} has no help"
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", *rec.plugin.parts, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "Usage" in r.stdout


def test_every_command_has_a_test():
    """Meta-test: each registered command path appears in some test file as a CLI call."""
    text = "\n".join(p.read_text() for p in (ROOT / "tests").rglob("test_*.py"))
    missing = []
    for rec in _all_commands():
        parts = rec.plugin.parts if rec.plugin else rec.name.split(".")
        pat = r"[\"']" + r"[\"'],\s*[\"']".join(map(re.escape, parts)) + r"[\"']"
        if not re.search(pat, text) and not re.search(r"[\"']" + re.escape(" ".join(parts)) + r"[\"']", text):
            missing.append(rec.name)
    assert not missing, f"commands without a CLI test: {missing}"
