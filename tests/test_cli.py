"""Shared CLI behaviour: exit codes, one-line errors, --quiet, --debug, --version."""

from __future__ import annotations

import subprocess
import sys

from conftest import DATA


def test_version_and_help(cli):
    r = cli("--version")
    assert r.code == 0 and r.out.startswith("cardiomesh ")
    r = cli("--help")
    assert r.code == 0 and "info" in r.out and "convert" in r.out


def test_unknown_command_and_option_exit_2(cli):
    assert cli("frobnicate").code == 2
    r = cli("info", DATA / "lv_ellipsoid_wall.vtp", "--no-such-option")
    assert r.code == 2 and "No such option" in r.err


def test_missing_file_is_one_line(cli):
    r = cli("info", "does-not-exist.vtp")
    assert r.code == 2
    assert r.err.strip().splitlines() == ["error: does-not-exist.vtp: no such file"]


def test_quiet_anywhere(cli, tmp_path):
    r = cli("convert", DATA / "lv_ellipsoid_wall.vtp", tmp_path / "w.vtu", "--quiet")
    assert r.code == 0 and r.err == ""
    r = cli("-q", "convert", DATA / "lv_ellipsoid_wall.vtp", tmp_path / "w2.vtu")
    assert r.code == 0 and r.err == ""
    r = cli("convert", DATA / "lv_ellipsoid_wall.vtp", tmp_path / "w3.vtu")
    assert "wrote" in r.err


def test_sidecar_provenance(cli, tmp_path):
    import json

    out = tmp_path / "w.vtu"
    assert cli("convert", DATA / "lv_ellipsoid_wall.mesh", out).code == 0
    side = json.loads((tmp_path / "w.vtu.json").read_text())
    prov = side["provenance"]
    assert prov["tool"] == "cardiomesh" and prov["command"][:2] == ["cardiomesh", "convert"]
    assert prov["inputs"][0]["path"] == "lv_ellipsoid_wall.mesh" and len(prov["inputs"][0]["sha256"]) == 64


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "check", str(DATA / "lv_ellipsoid_wall.vtp")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_a_value_numpy_cannot_read_in_its_environment_is_no_internal_error(tmp_path):
    """NUMPY_MADVISE_HUGEPAGE=yes made numpy's import raise (it reads the variable with int()):
    every command ended in an internal error (exit 1).  cardiomesh replaces such a value with
    its own default (0) and keeps an integer the user gave."""
    import os

    for value in ("yes", "", "1"):
        env = {**os.environ, "NUMPY_MADVISE_HUGEPAGE": value}
        out = tmp_path / f"s{len(value)}.vtp"
        probe = "import cardiomesh_cli, os, numpy; print(os.environ['NUMPY_MADVISE_HUGEPAGE'])"
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
        assert r.returncode == 0 and r.stdout.strip() == (value if value == "1" else "0"), (value, r.stderr)
        r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "sample", "lv-wall", "-o", str(out)],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0 and out.exists(), (value, r.stderr)
