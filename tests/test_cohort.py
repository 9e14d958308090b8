"""examples/cohort: 3 subjects (one broken) by the Makefile and by Snakemake — the
good ones complete, the broken one reports a one-line reason, a rerun does nothing
for finished subjects, and a step killed mid-write (SIGKILL) leaves no target."""

from __future__ import annotations

import glob
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import DATA, ROOT

COHORT = ROOT / "examples" / "cohort"
BIN = Path(sys.executable).parent
ENV = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
# the tests build the Gmsh file of each subject (the picture step is left out to stay light)
FINAL = "tets.msh"


@pytest.fixture
def subjects(tmp_path):
    d = tmp_path / "subjects"
    d.mkdir()
    shutil.copy(DATA / "lv_ellipsoid_endo_closed.vtp", d / "endo.vtp")
    shutil.copy(DATA / "biv_lv_endo_closed.vtp", d / "lv.vtp")
    shutil.copy(DATA / "bad" / "self_intersecting_wall.vtp", d / "broken.vtp")  # repair cannot fix it
    return d


def make(tmp_path, subjects, *targets, **kw):
    cmd = ["make", "-f", str(COHORT / "Makefile"), f"SUBJECTS={subjects}", f"BUILD={tmp_path / 'build'}",
           "H=4", f"FINAL_STEPS={FINAL}", *targets]
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=tmp_path, **kw)


def snakemake(tmp_path, subjects):
    # the same rules; the Gmsh conversion (tested with make) is left out to stay light
    cmd = [str(BIN / "snakemake"), "-s", str(COHORT / "Snakefile"), "--cores", "2", "--keep-going",
           "--config", f"subjects={subjects}", f"build={tmp_path / 'build'}", "size=4", "final=tets.vtu"]
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=tmp_path)


def check_good_subjects(build: Path, final: str = FINAL):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    for s, tags in (("endo", {6, 101}), ("lv", {3, 103})):
        m = read_mesh(build / s / final)
        assert m.n_cells > 100 and set(map(int, m.face_tags)) == tags, s
        assert failures(m, ["no_inverted", "conforming"]) == [], s
    assert not (build / "broken" / "repaired.vtp").exists()


def summary_lines(text: str) -> dict[str, str]:
    rows = {}
    for line in text.splitlines():
        parts = line.split(None, 2)
        if len(parts) >= 2 and parts[1] in ("done", "FAILED"):
            rows[parts[0]] = line
    return rows


def mtimes(build: Path) -> dict[str, int]:
    return {str(p.relative_to(build)): p.stat().st_mtime_ns for p in build.rglob("*")
            if p.is_file() and "logs" not in p.parts}


def test_makefile_cohort(tmp_path, subjects):
    r = make(tmp_path, subjects, "-j", "2")
    assert r.returncode != 0  # one subject failed
    out = r.stdout
    build = tmp_path / "build"
    check_good_subjects(build)
    # the broken subject: one line naming the file and the reason, and only its own targets failed
    fail = [line for line in out.splitlines() if "FAILED" in line and line.startswith("broken:")]
    assert len(fail) == 1 and "broken.vtp" in fail[0] and "self-intersect" in fail[0]
    rows = summary_lines(out)
    assert rows["endo"].split()[1] == rows["lv"].split()[1] == "done"
    assert rows["broken"].split()[1] == "FAILED" and "repair:" in rows["broken"] and "self-intersect" in rows["broken"]
    assert "2 done, 1 failed" in out
    # a rerun does nothing for the finished subjects
    before = mtimes(build)
    r2 = make(tmp_path, subjects, "-j", "2")
    assert r2.returncode != 0
    assert mtimes(build) == before
    assert "endo:" not in r2.stdout.replace("endo ", "") and "lv:" not in r2.stdout
    assert "broken: repair FAILED" in r2.stdout
    # one subject alone
    r3 = make(tmp_path, subjects, "subject-endo")
    assert r3.returncode == 0 and "Nothing to be done" in r3.stdout and "ok" not in r3.stdout


def test_snakemake_cohort(tmp_path, subjects):
    r = snakemake(tmp_path, subjects)
    assert r.returncode != 0
    build = tmp_path / "build"
    check_good_subjects(build, "tets.vtu")
    text = r.stdout + r.stderr
    fail = [line for line in text.splitlines() if line.startswith("broken: repair FAILED")]
    assert len(fail) == 1 and "self-intersect" in fail[0]
    rows = summary_lines(text)
    assert rows["endo"].split()[1] == rows["lv"].split()[1] == "done" and rows["broken"].split()[1] == "FAILED"
    before = mtimes(build)
    r2 = snakemake(tmp_path, subjects)
    assert mtimes(build) == before
    text2 = r2.stdout + r2.stderr
    assert "endo: " not in text2 and "lv: " not in text2  # nothing ran for the finished ones
    assert "broken: repair FAILED" in text2


def _big_tet_mesh(n: int = 30):
    """A structured tetrahedral cube (6·n³ tets), tagged, built with numpy."""
    from cardiomesh_cli.mesh import VolumeMesh
    from cardiomesh_cli.kernels.topology import tet_boundary_faces, tet_volumes

    x = np.arange(n + 1, dtype=float)
    pts = np.stack(np.meshgrid(x, x, x, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    v = np.stack([idx[i:n + i, j:n + j, k:n + k].ravel() for i in (0, 1) for j in (0, 1) for k in (0, 1)], 1)
    tets = np.concatenate([np.stack([v[:, 0], v[:, a], v[:, b], v[:, 7]], 1)
                           for a, b in ((4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3))])
    neg = tet_volumes(pts, tets) < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    faces, _ = tet_boundary_faces(tets)
    return VolumeMesh(pts, tets, "tetra", np.ones(len(tets), np.int32), faces, np.full(len(faces), 2, np.int32))


def test_sigkill_mid_write_leaves_no_target_and_make_rebuilds_it(tmp_path):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.options import save

    subjects = tmp_path / "subjects"
    subjects.mkdir()
    shutil.copy(DATA / "lv_ellipsoid_endo_closed.vtp", subjects / "big.vtp")
    d = tmp_path / "build" / "big"
    d.mkdir(parents=True)
    # the earlier steps are done (older targets first); the Gmsh conversion of a large mesh remains
    shutil.copy(DATA / "lv_ellipsoid_endo_closed.vtp", d / "repaired.vtp")
    mesh = _big_tet_mesh(30)
    save(mesh, d / "tets.vtu")
    t = time.time()
    os.utime(subjects / "big.vtp", (t - 30, t - 30))
    os.utime(d / "repaired.vtp", (t - 20, t - 20))
    target = d / "tets.msh"
    pattern = str(d / ".cardiomesh-tmp-*-tets.msh")  # atomic_write's temporaries (issue 15)
    proc = subprocess.Popen(["make", "-f", str(COHORT / "Makefile"), f"SUBJECTS={subjects}",
                             f"BUILD={tmp_path / 'build'}", str(target)],
                            env=ENV, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    killed_at = None
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:
        tmps = glob.glob(pattern)
        if tmps and os.path.getsize(tmps[0]) > 0:
            os.killpg(proc.pid, signal.SIGKILL)
            killed_at = os.path.getsize(tmps[0])
            break
        time.sleep(0.002)
    proc.wait()
    assert killed_at is not None, "the write finished before it could be killed"
    # killed mid-write: a partial temporary file, but no target
    assert not target.exists()
    partial = glob.glob(pattern)
    assert len(partial) == 1 and not Path(partial[0]).read_bytes().rstrip().endswith(b"$EndComments")
    # the next make rebuilds the target, complete, and clears the stale temporary file
    r = make(tmp_path, subjects, str(target))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "big: convert ok" in r.stdout
    assert glob.glob(pattern) == []
    back = read_mesh(target)
    assert back.n_cells == mesh.n_cells and back.n_faces == mesh.n_faces
    assert np.allclose(back.points, mesh.points)
    # and a further make has nothing to do
    r = make(tmp_path, subjects, str(target))
    assert r.returncode == 0 and "convert" not in r.stdout


def test_profiles_are_valid_snakemake_settings(tmp_path, subjects):
    """The local profile runs as is; the SLURM profile's settings are valid Snakemake
    options (checked by a dry run without the executor line, which needs the
    snakemake-executor-plugin-slurm package on the cluster)."""
    import yaml

    slurm = yaml.safe_load((COHORT / "profiles" / "slurm" / "config.yaml").read_text())
    assert slurm["executor"] == "slurm" and slurm["keep-going"] is True
    assert {"slurm_partition", "runtime", "mem_mb"} <= set(slurm["default-resources"])
    prof = tmp_path / "prof"
    prof.mkdir()
    (prof / "config.yaml").write_text(yaml.safe_dump({k: v for k, v in slurm.items() if k != "executor"}))
    for profile in (prof, COHORT / "profiles" / "local"):
        r = subprocess.run([str(BIN / "snakemake"), "-s", str(COHORT / "Snakefile"), "--profile", str(profile), "-n",
                            "--config", f"subjects={subjects}", f"build={tmp_path / 'build'}"],
                           capture_output=True, text=True, env=ENV, cwd=tmp_path)
        assert r.returncode == 0, r.stderr[-500:]
        assert "repair" in r.stdout and "tetmesh" in r.stdout
