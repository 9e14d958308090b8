"""A self-contained product: a clone of HEAD in an empty folder (nothing beside it)
builds a wheel; the wheel, installed non-editable into a fresh virtual environment,
runs the samples and the paper's pipelines by name from a folder outside the clone.
And nothing in the repository needs the developers' reference folder ``shared/``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow


def _git(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True)


def test_nothing_needs_the_shared_folder():
    """`git grep shared/` finds only the changelog's history and this very check."""
    r = subprocess.run(["git", "grep", "-n", "-I", "shared/"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode in (0, 1), r.stderr
    hits = [ln for ln in r.stdout.splitlines() if not ln.startswith(("CHANGELOG.md:", "tests/test_install.py:"))]
    assert hits == []
    # and no tracked file refers to the folder beside the repository at all
    r = subprocess.run(["git", "grep", "-n", "-I", "-e", "parent / \"shared\"", "-e", "\\.\\./shared"],
                       cwd=ROOT, capture_output=True, text=True)
    assert [ln for ln in r.stdout.splitlines() if not ln.startswith(("CHANGELOG.md:", "tests/test_install.py:"))] == []


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(cardiomesh executable of a fresh venv with the wheel of a clean clone, work folder)."""
    if shutil.which("git") is None:
        pytest.fail("git is needed to clone the repository")
    base = tmp_path_factory.mktemp("install")
    empty = base / "empty"          # an empty folder: the clone has no siblings at all
    empty.mkdir()
    clone = empty / "cardiomesh"
    _git("clone", "-q", "--no-hardlinks", str(ROOT), str(clone), cwd=base)
    assert sorted(p.name for p in empty.iterdir()) == ["cardiomesh"]
    dist = base / "dist"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-w", str(dist), str(clone)], capture_output=True, text=True, cwd=base)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = dist.glob("cardiomesh-*.whl")
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
    vpy = venv / "bin" / "python"
    # the venv sees the already installed dependencies (CI stays fast), but not this
    # checkout: a .pth line adds the running environment's site-packages as plain
    # paths (their own .pth files, e.g. an editable cardiomesh, are not processed)
    vsite = Path(subprocess.run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                capture_output=True, text=True, check=True).stdout.strip())
    # every site folder the running interpreter imports from (its venv's, and the system's
    # when that venv was made with --system-site-packages)
    deps = {p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")}
    deps |= {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (vsite / "_cardiomesh_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    r = subprocess.run([str(vpy), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    work = base / "elsewhere"
    work.mkdir()
    # the clone is not needed any more: remove it, so nothing can be read from it
    shutil.rmtree(clone)
    return venv / "bin" / "cardiomesh", work


def _run(exe, work, *args, timeout=600):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["PATH"] = str(Path(exe).parent) + os.pathsep + env.get("PATH", "")
    return subprocess.run([str(exe), *args], cwd=work, capture_output=True, text=True, timeout=timeout, env=env)


def test_wheel_is_self_contained(installed):
    exe, work = installed
    py = exe.parent / "python"
    where = subprocess.run([str(py), "-c", "import cardiomesh_cli, cardiomesh_plugins; "
                            "print(cardiomesh_cli.__file__); print(cardiomesh_plugins.__file__)"],
                           cwd=work, capture_output=True, text=True, check=True).stdout.split()
    venv = exe.parent.parent
    assert all(Path(w).is_relative_to(venv) for w in where), where  # non-editable: the wheel's own files
    r = _run(exe, work, "sample", "--list")
    assert r.returncode == 0, r.stderr
    names = [ln.split(":")[0] for ln in r.stdout.splitlines() if ln and not ln.startswith(" ")]
    assert {"lv-wall", "biv-wall", "lv-tets", "heart"} <= set(names)
    r = _run(exe, work, "run", "--list")
    assert r.returncode == 0, r.stderr
    assert {ln.split(":")[0] for ln in r.stdout.splitlines()} == {"lv-muscle", "biventricular", "left-heart",
                                                                   "two-chambers"}


def test_wheel_runs_the_biventricular_pipeline(installed):
    exe, work = installed
    out = work / "OUT"
    r = _run(exe, work, "-q", "run", "biventricular", "-o", "OUT")
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stderr == ""
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    saved = sorted(p.name for p in out.iterdir())
    assert saved == sorted(["biv_sized.vtp", "biv_sized.vtp.json", "biv_surface.vtp", "biv_surface.vtp.json",
                            "biv_tets.vtu", "biv_tets.vtu.json", "biv_fibres.vtu", "biv_fibres.vtu.json"])
    surf = read_mesh(out / "biv_surface.vtp")
    assert failures(surf, ["closed", "manifold", "oriented", "outward", "tags"]) == []
    assert set(np.unique(surf.tags).tolist()) == {1, 11, 12, 21, 22}
    tets = read_mesh(out / "biv_tets.vtu")
    assert tets.n_cells > 1000
    assert failures(tets, ["no_inverted", "conforming", "tagged"]) == []
    vol = topology.tet_volumes(tets.points, tets.cells)
    assert vol.min() > 0
    assert set(np.unique(tets.face_tags).tolist()) == {1, 11, 12, 21, 22}
