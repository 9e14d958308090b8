"""Issue 15: hostile pipelines, bad inputs, refused values, kills and sidecars.

Each test names the numbered defect of the issue it guards."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def tube_vtp(tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    p = tmp_path / "in" / "tube.vtp"
    p.parent.mkdir()
    write_mesh(generate("tube"), p)
    return p


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _one_error_line(err: str, name: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and name in lines[0], err
    assert "internal error" not in lines[0], err
    return lines[0]


# ---------------------------------------------------------------- 1-4 pipelines


@pytest.mark.parametrize("ext", ["/../../../ABS.vtp", "../x.vtp", ".vtp/../../y", "exe", "vtp x"])
def test_1_ext_is_a_plain_extension_from_the_format_list(cli, tmp_path, tube_vtp, ext):
    victim = tmp_path / "ABS.vtp"
    victim.write_text("precious")
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n"
                    f"    ext: {json.dumps(ext)}\n  - run: transform\n    in: \"@transform\"\n")
    before = _files(tmp_path)
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 2
    assert "ext" in _one_error_line(r.err, "p.yaml")
    assert victim.read_text() == "precious"
    assert _files(tmp_path) == before


def test_1_a_valid_ext_still_works(cli, tmp_path, tube_vtp):
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n    ext: vtk\n")
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 0, r.err
    assert (tmp_path / "out" / "transform.vtk").is_file()


@pytest.mark.parametrize("save", ["link/x.vtp", "flink.vtp"])
def test_2_a_symlink_in_the_output_folder_cannot_lead_a_write_outside(cli, tmp_path, tube_vtp, save):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.vtp").write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "link").symlink_to(outside, target_is_directory=True)
    (out / "flink.vtp").symlink_to(outside / "x.vtp")
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n    save: {save}\n")
    r = cli("run", spec, "-o", out)
    assert r.code == 2
    assert "outside the output folder" in _one_error_line(r.err, save.split("/")[0])
    assert sorted(p.name for p in outside.iterdir()) == ["x.vtp"]
    assert (outside / "x.vtp").read_text() == "precious"


def _bomb(levels: int, where: str) -> str:
    lines = ["vars:", "  a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels + 1):
        lines.append(f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    if where == "vars":
        return "\n".join(lines + ["steps:", "  - run: transform", "    in: t.vtp"]) + "\n"
    return "\n".join(lines + ["steps:", "  - run: transform", f"    in: *a{levels}"]) + "\n"


@pytest.mark.parametrize("where", ["vars", "in"])
@pytest.mark.parametrize("dry", [True, False])
def test_3_yaml_alias_bomb_is_refused_fast(cli, tmp_path, where, dry):
    spec = tmp_path / "bomb.yaml"
    spec.write_text(_bomb(8, where))
    t0 = time.perf_counter()
    r = cli("run", spec, "-o", tmp_path / "out", *(["--dry-run"] if dry else []))
    assert time.perf_counter() - t0 < 5
    assert r.code == 2
    assert "aliases expand" in _one_error_line(r.err, "bomb.yaml")


def test_3_variable_substitution_bomb_is_refused(cli, tmp_path):
    lines = ["vars:", "  v0: " + "x" * 100]
    for i in range(1, 8):
        lines.append(f"  v{i}: \"" + "${v%d}" % (i - 1) * 10 + "\"")
    spec = tmp_path / "sub.yaml"
    spec.write_text("\n".join(lines + ["steps:", "  - run: transform", "    in: ${v7}"]) + "\n")
    r = cli("run", spec, "--dry-run")
    assert r.code == 2
    assert "substitution" in _one_error_line(r.err, "sub.yaml")


@pytest.mark.parametrize("blob", [bytes(range(256)) * 8, b"\x93\xff\xfe" * 100, b"steps: [\x00\x00]", b"42\n", b"- a\n- b\n"])
def test_4_random_bytes_are_not_a_yaml_pipeline(cli, tmp_path, blob):
    spec = tmp_path / "r.yaml"
    spec.write_bytes(blob)
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 2
    line = _one_error_line(r.err, "r.yaml")
    assert "not a YAML pipeline" in line or "not valid YAML" in line
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- 5-9 internal errors


from cmdargs import argv_for, registered, with_inputs  # noqa: E402

COMMANDS = registered()


@pytest.fixture(scope="module")
def polyline_vtp(tmp_path_factory):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    d = tmp_path_factory.mktemp("poly")
    write_mesh(generate("tube"), d / "tube.vtp")
    assert main(["-q", "rings", str(d / "tube.vtp"), "-o", str(d / "rings.vtp")]) == 0
    return d / "rings.vtp"


@pytest.mark.parametrize("plugin,cmd", with_inputs(COMMANDS), ids=[p.path for p, _ in with_inputs(COMMANDS)])
def test_5_every_command_says_a_polyline_file_holds_lines(cli, tmp_path, polyline_vtp, plugin, cmd):
    out = tmp_path / "out"
    out.mkdir()
    r = cli("-q", *argv_for(plugin, cmd, [polyline_vtp], out))
    assert r.code == 2, r.err
    line = _one_error_line(r.err, "rings.vtp")
    assert "lines" in line or "not a YAML pipeline" in line
    assert not list(out.iterdir())


def test_5_polyline_step_in_a_pipeline(cli, tmp_path, polyline_vtp):
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: remesh\n    in: {polyline_vtp}\n    with: {{size: 2}}\n")
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 2
    assert "holds lines" in _one_error_line(r.err, "rings.vtp")


def _degenerate(tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    m = generate("tube")
    a, b, c = m.triangles[100]
    m.points[c] = (m.points[a] + m.points[b]) / 2  # a zero-area triangle
    p = tmp_path / "degenerate.vtp"
    write_mesh(m, p)
    return p


def test_6_remesh_checks_degenerate_triangles_first(cli, tmp_path):
    p = _degenerate(tmp_path)
    r = cli("remesh", p, "--size", "2", "-o", tmp_path / "r.vtp")
    assert r.code == 2
    assert "degenerate" in _one_error_line(r.err, "degenerate.vtp")
    assert not (tmp_path / "r.vtp").exists()


@pytest.mark.parametrize("size", ["inf", "-inf", "nan", "0", "-1"])
def test_7_tetmesh_size_must_be_a_finite_positive_length(cli, tmp_path, size):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    write_mesh(generate("shell"), tmp_path / "s.vtp")
    r = cli("tetmesh", tmp_path / "s.vtp", "--size", size, "-o", tmp_path / "t.vtu")
    assert r.code == 2
    _one_error_line(r.err, "--size")


def test_7_threads_are_capped_at_the_core_count(cli, tmp_path, monkeypatch):
    from cardiomesh_cli import values
    from cardiomesh_cli.algorithms import tetrahedral_meshing as volume
    from cardiomesh_cli.io import write_mesh
    from conftest import icosphere
    from cardiomesh_cli.mesh import Surface

    v, f = icosphere(5.0, 2)
    write_mesh(Surface(v, f, np.ones(len(f), np.int32)), tmp_path / "s.vtp")
    seen = []
    real = volume.conforming_tetmesh

    def spy(*a, threads=1, **kw):
        seen.append(threads)
        return real(*a, threads=threads, **kw)
    monkeypatch.setattr(volume, "conforming_tetmesh", spy)
    r = cli("-q", "tetmesh", tmp_path / "s.vtp", "--engine", "conforming", "--threads", "100000", "-o", tmp_path / "t.vtu")
    assert r.code == 0, r.err
    assert seen == [values.core_count()]


@pytest.mark.parametrize("args", [["tag", "constant", "--tag", "2147483648"], ["tag", "constant", "--tag", "-2147483649"],
                                  ["tag", "connectivity", "--offset", "99999999999"],
                                  ["extract", "--tags", "1,99999999999"]])
def test_8_tags_are_int32(cli, tmp_path, tube_vtp, args):
    r = cli(*args[:-2], tube_vtp, *args[-2:], "-o", tmp_path / "t.vtp")
    assert r.code == 2
    assert "32-bit" in _one_error_line(r.err, args[-2])
    assert not (tmp_path / "t.vtp").exists()


def test_9_unwritable_output_paths_exit_2_naming_the_output(cli, tmp_path, tube_vtp):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    afile = tmp_path / "afile"
    afile.write_text("x")
    try:
        cases = [(ro / "t.vtp", "t.vtp"), (afile / "t.vtp", "afile"), (tmp_path / ("n" * 300 + ".vtp"), "nnnn"),
                 (afile / "sub" / "t.vtp", "afile")]
        for target, shown in cases:
            r = cli("-q", "transform", tube_vtp, "--scale", "2", "-o", target)
            if os.geteuid() == 0 and target.parent == ro:
                continue  # root writes into read-only folders
            assert r.code == 2, (target, r.err)
            _one_error_line(r.err, shown)
    finally:
        ro.chmod(0o755)
    assert afile.read_text() == "x"


# ---------------------------------------------------------------- 10 refused values


@pytest.mark.parametrize("args", [
    ["remesh", "IN", "--size", "2", "--hausdorff", "nan"],
    ["remesh", "IN", "--size", "2", "--gradation", "nan"],
    ["remesh", "IN", "--size", "2", "--gradation", "inf"],
    ["tag", "clip-array", "IN", "--array", "x", "--value", "nan"],
    ["tag", "clip-array", "IN", "--array", "x", "--value", "inf"],
    ["tag", "simple-array", "IN", "--array", "x", "--range", "0", "nan"],
    ["convert", "IN", "OUT", "--scale", "0"],
    ["convert", "IN", "OUT", "--scale", "-inf"],
    ["convert", "IN", "OUT", "--scale", "nan"],
    ["transform", "IN", "--translate", "nan,0,0"],
    ["transform", "IN", "--scale", "inf"],
    ["sample", "tube", "--size", "inf"],
    ["size", "constant", "IN", "--value", "inf"],
    ["tag", "draw", "IN", "--loop", "IN", "--inside", "nan,0,0"],
])
def test_10_non_finite_and_non_positive_values_are_refused(cli, tmp_path, tube_vtp, args):
    out = tmp_path / "out"
    out.mkdir()
    target = out / ("o.vtu" if args[0] == "convert" else "o.vtp")
    argv = [str(tube_vtp) if a == "IN" else str(target) if a == "OUT" else a for a in args]
    if "OUT" not in args:
        argv += ["-o", str(target)]
    r = cli(*argv)
    assert r.code == 2, r.err
    line = _one_error_line(r.err, "")
    assert any(w in line for w in ("finite", "positive", "zero", "X,Y,Z")), line
    assert not list(out.iterdir())


def test_10_ring_selector_point_must_be_finite(cli, tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    write_mesh(generate("lv-open"), tmp_path / "lv.vtp")
    write_mesh(generate("atrium-open"), tmp_path / "at.vtp")
    r = cli("connect", "surfaces", tmp_path / "lv.vtp", tmp_path / "at.vtp", "--ring1", "near:nan,0,0", "-o", tmp_path / "c.vtp")
    assert r.code == 2
    assert "finite" in _one_error_line(r.err, "ring1")


def test_10_every_length_option_is_declared_a_length():
    """An option whose help says its value is in file units is checked as a positive
    length: a new command cannot forget (the check comes from the declaration)."""
    from cardiomesh_cli.values import harden  # noqa: F401

    undeclared = []
    for plugin, cmd in COMMANDS:
        for p in cmd.params:
            if getattr(p, "param_type_name", "") != "option" or "float" not in str(p.bare_type()):
                continue
            text = (p.help or "").lower()
            # areas (repair --min-island-area), and bounds that may be 0 or +inf (size array --min/--max),
            # are not positive lengths: their commands check them
            is_area = "squared" in text or ">= 0" in text or "≥ 0" in text or "+inf" in text
            if ("edge length" in text or "(file units" in text or "mesh size" in text) and "offset" not in text \
                    and not is_area:
                if (p.metavar or "") != "LENGTH":
                    undeclared.append(f"{plugin.path} {p.opts[0]}")
    assert not undeclared


def test_10_every_pass_count_option_has_a_bound():
    """An option counting passes over the surface (iterations, radius in rings, rounds) has an
    upper bound: an unbounded count from a script or a pipeline file ran for hours
    (curvature --smooth-iterations 100000000, tag harmonic-array --relax-iterations ...)."""
    import re

    counts = re.compile(r"iteration|radius|passes|rounds|smoothing|--rbs")
    unbounded = []
    for plugin, cmd in COMMANDS:
        for p in cmd.params:
            if getattr(p, "param_type_name", "") != "option" or not counts.search(" ".join(p.opts)):
                continue
            if "int" not in str(p.bare_type()):
                continue
            if getattr(p, "max", None) is None and "at most" not in (p.help or "") \
                    and "0 to" not in (p.help or ""):
                unbounded.append(f"{plugin.path} {p.opts[0]}")
    assert not unbounded


@pytest.mark.parametrize("args", [["curvature", "IN", "--smooth-iterations", "100000000"],
                                  ["curvature", "IN", "--radius", "1000"],
                                  ["tag", "harmonic-array", "IN", "--array", "f", "--value", "1",
                                   "--relax-iterations", "100000000"],
                                  ["tag", "harmonic-array", "IN", "--array", "f", "--value", "1",
                                   "--smooth-iterations", "100000000"]])
def test_10_huge_pass_counts_are_refused_at_once(cli, tmp_path, tube_vtp, args):
    r = cli(*[str(tube_vtp) if a == "IN" else a for a in args], "-o", tmp_path / "x.vtp")
    assert r.code == 2
    assert "less than or equal" in _one_error_line(r.err, args[-2])
    assert not (tmp_path / "x.vtp").exists()


# ---------------------------------------------------------------- 17 usage errors


@pytest.mark.parametrize("args,name", [(["tethex", "IN", "--rbs", "7", "-o", "x.vtu"], "--rbs"),
                                       (["convert", "IN", "-o", "x.vtu"], "-o"),
                                       (["remesh", "IN", "--size", "abc", "-o", "x.vtp"], "--size"),
                                       (["tetmesh", "--bogus", "IN", "-o", "x.vtu"], "--bogus")])
def test_17_click_usage_errors_are_one_error_line(cli, tube_vtp, args, name):
    r = cli(*[str(tube_vtp) if a == "IN" else a for a in args])
    assert r.code == 2
    line = _one_error_line(r.err, name)
    assert "Usage" not in r.err and "Try " not in r.err
    assert "--help" in line


# ---------------------------------------------------------------- 11 element budget


@pytest.fixture(scope="module")
def shell_files(tmp_path_factory):
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    d = tmp_path_factory.mktemp("shell")
    write_mesh(generate("shell", size=3.0), d / "shell.vtp")
    assert main(["-q", "tetmesh", str(d / "shell.vtp"), "-o", str(d / "shell.vtu")]) == 0
    assert main(["-q", "size", "constant", str(d / "shell.vtp"), "--value", "1e-6", "-o", str(d / "tiny.vtp")]) == 0
    return d


@pytest.mark.parametrize("args", [
    ["remesh", "S", "--size", "1e-6"],
    ["remesh", "TINY", "--size-array", "h"],
    ["tetmesh", "S", "--size", "1e-6"],
    ["tetmesh", "TINY", "--size-array", "h"],
    ["sample", "shell", "--size", "1e-6"],
    ["connect", "boolean", "S", "S", "--size", "1e-4", "--clip-distance", "1"],
    ["refine", "V", "--array", "x", "--alpha", "1e-6", "--beta", "1", "--min", "1e-6"],
    ["tethex", "V", "--rbs", "6"],
])
def test_11_sizes_that_need_billions_of_elements_are_refused_before_work(cli, tmp_path, shell_files, args):
    out = tmp_path / "out"
    out.mkdir()
    argv = [str(shell_files / {"S": "shell.vtp", "TINY": "tiny.vtp", "V": "shell.vtu"}[a]) if a in ("S", "TINY", "V") else a
            for a in args]
    if args[0] == "refine":  # the driving array: a distance-like field on the volume
        from cardiomesh_cli.io import read_mesh, write_mesh

        v = read_mesh(shell_files / "shell.vtu")
        v.point_data["x"] = np.abs(v.points[:, 0]) + 1.0
        write_mesh(v, tmp_path / "v.vtu")
        argv[1] = str(tmp_path / "v.vtu")
    ext = ".vtu" if args[0] in ("tetmesh", "refine", "tethex") else ".vtp"
    t0 = time.perf_counter()
    r = cli(*argv, "--max-elements", "20000000", "-o", out / f"o{ext}")
    assert time.perf_counter() - t0 < 20
    assert r.code == 2, r.err
    line = _one_error_line(r.err, "")
    assert "would make" in line and "--max-elements 20000000" in line
    assert not list(out.iterdir())


def test_11_the_estimate_is_close_to_what_the_meshers_make(cli, tmp_path, shell_files):
    from cardiomesh_cli.budget import estimate_surface, estimate_volume
    from cardiomesh_cli.io import read_mesh

    s = read_mesh(shell_files / "shell.vtp")
    assert cli("-q", "remesh", shell_files / "shell.vtp", "--size", "1.5", "-o", tmp_path / "r.vtp").code == 0
    n_tri = read_mesh(tmp_path / "r.vtp").n_cells
    assert 0.6 < estimate_surface(s, 1.5) / n_tri < 1.6
    assert cli("-q", "tetmesh", shell_files / "shell.vtp", "--size", "1.5", "-o", tmp_path / "t.vtu").code == 0
    n_tet = read_mesh(tmp_path / "t.vtu").n_cells
    assert 0.6 < estimate_volume(s, 1.5) / n_tet < 1.6
    # a budget just below the estimate refuses, one above it runs
    est = int(estimate_surface(s, 1.5))
    assert cli("-q", "remesh", shell_files / "shell.vtp", "--size", "1.5", "--max-elements", est - 1, "-o", tmp_path / "r2.vtp").code == 2
    assert cli("-q", "remesh", shell_files / "shell.vtp", "--size", "1.5", "--max-elements", est + 1, "-o", tmp_path / "r2.vtp").code == 0


def test_11_tethex_budget_is_the_exact_count(cli, tmp_path, shell_files):
    from cardiomesh_cli.io import read_mesh

    n_tet = read_mesh(shell_files / "shell.vtu").n_cells
    exact = n_tet * 4 * 8
    assert cli("-q", "tethex", shell_files / "shell.vtu", "--rbs", "1", "--max-elements", exact - 1, "-o", tmp_path / "h.vtu").code == 2
    assert cli("-q", "tethex", shell_files / "shell.vtu", "--rbs", "1", "--max-elements", exact, "-o", tmp_path / "h.vtu").code == 0
    assert read_mesh(tmp_path / "h.vtu").n_cells == exact


# ---------------------------------------------------------------- 12-14 kills and sidecars

import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

TMP_PREFIX = ".cardiomesh-tmp-"  # the README's name for temporaries (checked against the code below)

WRITER = """
import sys, time
from pathlib import Path
from cardiomesh_cli.io import atomic_write

def w(tmp):
    Path(tmp).write_bytes(b"partial" * 1000)
    print("writing", flush=True)
    time.sleep(120)

atomic_write(Path(sys.argv[1]), w)
"""


def _start_writer(target: Path):
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    return proc


def _cardiomesh(*args, check=True, env_extra=None):
    env = dict(os.environ, **(env_extra or {}))
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", *map(str, args)], capture_output=True, text=True, env=env)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def test_12_a_killed_write_leaves_a_recognisable_temporary_that_the_next_write_removes(tmp_path, tube_vtp):
    out = tmp_path / "out"
    out.mkdir()
    alive = _start_writer(out / "busy.vtp")  # a writer still at work in the same folder
    try:
        killed = _start_writer(out / "o.vtp")
        killed.send_signal(signal.SIGKILL)
        killed.wait()
        temporaries = {p.name for p in out.iterdir()}
        assert len(temporaries) == 2 and all(n.startswith(TMP_PREFIX) for n in temporaries), temporaries
        mine = {n for n in temporaries if n.startswith(f"{TMP_PREFIX}{alive.pid}-")}
        assert len(mine) == 1 and all(n.endswith(("-busy.vtp", "-o.vtp")) for n in temporaries)
        assert not (out / "o.vtp").exists()  # never a partial target
        _cardiomesh("-q", "transform", tube_vtp, "--scale", "2", "-o", out / "later.vtp")
        # the killed writer's temporary is gone, the live writer's is kept
        assert {p.name for p in out.iterdir()} == {"later.vtp", "later.vtp.json"} | mine
    finally:
        alive.kill()
        alive.wait()


KILL_AT = """
import os, signal, sys
import cardiomesh_cli.options as options
import cardiomesh_cli.io as io
where = os.environ["KILL_AT"]
if where == "after_target":      # the target has been renamed into place, its sidecar not yet
    options.write_sidecar = lambda *a, **k: os.kill(os.getpid(), signal.SIGKILL)
elif where == "before_target":   # the old sidecar is aside, the target not yet renamed
    real = io.write_mesh
    def write_mesh(*a, **k):
        os.kill(os.getpid(), signal.SIGKILL)
    options_write = write_mesh
    io.write_mesh = write_mesh
from cardiomesh_cli.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _provenances(target: Path):
    from cardiomesh_cli.io import read_mesh

    inside = json.loads(read_mesh(target).field_data["cardiomesh_provenance"])
    side = target.with_name(target.name + ".json")
    return inside, (json.loads(side.read_text()) if side.exists() else None)


@pytest.mark.parametrize("where", ["after_target", "before_target"])
def test_13_a_kill_between_target_and_sidecar_never_pairs_them_wrongly(tmp_path, tube_vtp, where):
    out = tmp_path / "out"
    out.mkdir()
    target = out / "a.vtp"
    _cardiomesh("-q", "remesh", tube_vtp, "--size", "3", "-o", target)
    old_bytes = target.read_bytes()
    r = subprocess.run([sys.executable, "-c", KILL_AT, "-q", "remesh", str(tube_vtp), "--size", "2", "-o", str(target)],
                       env=dict(os.environ, KILL_AT=where), capture_output=True, text=True)
    assert r.returncode == -signal.SIGKILL
    inside, side = _provenances(target)
    if where == "before_target":
        assert target.read_bytes() == old_bytes
    else:
        assert target.read_bytes() != old_bytes
    # a sidecar, if any, describes the file beside it
    assert side is None or side["provenance"] == inside
    from cardiomesh_cli.options import sidecar_matches

    assert side is None or sidecar_matches(target)
    # and the next write leaves a consistent pair and no temporary
    _cardiomesh("-q", "remesh", tube_vtp, "--size", "2.5", "-o", out / "b.vtp")
    assert not [p for p in out.iterdir() if p.name.startswith(TMP_PREFIX)]
    assert sidecar_matches(out / "b.vtp") is True


def test_13_info_flags_a_sidecar_that_describes_another_file(cli, tmp_path, tube_vtp):
    for h, name in (("2", "a.vtp"), ("3", "b.vtp")):
        assert cli("-q", "remesh", tube_vtp, "--size", h, "-o", tmp_path / name).code == 0
    r = cli("info", tmp_path / "b.vtp", "--json")
    assert r.code == 0 and r.json()["sidecar"] == {"path": "b.vtp.json", "matches": True}
    (tmp_path / "b.vtp.json").write_text((tmp_path / "a.vtp.json").read_text())
    d = cli("info", tmp_path / "b.vtp", "--json").json()
    assert d["sidecar"]["matches"] is False
    assert any("describes another file" in x for x in d["defects"])


@pytest.mark.parametrize("args,name", [(["render", "IN"], "p.png"), (["report", "IN"], "r.html"), (["rings", "IN"], "r.vtp")])
def test_14_render_report_and_rings_write_a_sidecar(cli, tmp_path, tube_vtp, args, name):
    from cardiomesh_cli.options import sidecar_matches

    r = cli("-q", *[str(tube_vtp) if a == "IN" else a for a in args], "-o", tmp_path / name)
    assert r.code == 0, r.err
    side = json.loads((tmp_path / f"{name}.json").read_text())
    assert side["files"] == [name]
    assert side["provenance"]["inputs"][0]["path"] == "tube.vtp"
    assert sidecar_matches(tmp_path / name) is True


# ---------------------------------------------------------------- 16 bytes independent of -o


def test_16_mesh_bytes_do_not_depend_on_where_the_output_goes(tmp_path, tube_vtp, monkeypatch):
    from cardiomesh_cli.cli import main

    (tmp_path / "a").mkdir()
    (tmp_path / "b" / "deep").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert main(["-q", "remesh", os.path.relpath(tube_vtp), "--size", "2", "-o", "a/x.vtp"]) == 0
    assert main(["-q", "remesh", str(tube_vtp), "--size", "2", "-o", str(tmp_path / "b" / "deep" / "other.vtp")]) == 0
    monkeypatch.chdir(tube_vtp.parent)
    assert main(["-q", "remesh", "tube.vtp", "--size", "2", "--output=../c.vtp"]) == 0
    one = (tmp_path / "a" / "x.vtp").read_bytes()
    assert one == (tmp_path / "b" / "deep" / "other.vtp").read_bytes() == (tmp_path / "c.vtp").read_bytes()
    side = json.loads((tmp_path / "a" / "x.vtp.json").read_text())
    assert side["files"] == ["x.vtp"]  # the sidecar names the output
    assert side["provenance"]["command"] == ["cardiomesh", "remesh", "tube.vtp", "--size", "2", "-o", "OUTPUT"]


# ---------------------------------------------------------------- 18-19 messages


@pytest.fixture
def nan_vtp(tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    m = generate("tube")
    m.points[5] = np.nan
    write_mesh(m, tmp_path / "nan_coords.vtp")
    return tmp_path / "nan_coords.vtp"


@pytest.mark.parametrize("args", [["convert", "IN", "OUT"], ["extract", "IN", "-o", "OUT"],
                                  ["transform", "IN", "--scale", "2", "-o", "OUT"]])
def test_18_non_finite_input_is_named_as_the_input(cli, tmp_path, nan_vtp, args):
    out = tmp_path / "o.vtu" if args[0] == "convert" else tmp_path / "o.vtp"
    r = cli("-q", *[str(nan_vtp) if a == "IN" else str(out) if a == "OUT" else a for a in args])
    assert r.code == 2
    line = _one_error_line(r.err, "nan_coords.vtp")
    assert "non-finite" in line and out.name not in line


def test_18_extract_names_the_input_for_inherited_or_missing_faces(cli, tmp_path, shell_files):
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.mesh import Surface
    from conftest import icosphere

    v, f = icosphere(3.0, 1)
    fin = np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])  # a fin on edge (f0, f1): non-manifold
    pts = np.vstack([v, [[0.0, 0.0, 9.0]]])
    write_mesh(Surface(pts, fin, np.ones(len(fin), np.int32)), tmp_path / "fin.vtp")
    r = cli("-q", "extract", tmp_path / "fin.vtp", "-o", tmp_path / "e.vtp")
    assert r.code == 2
    assert "non-manifold" in _one_error_line(r.err, "fin.vtp")
    vol = read_mesh(shell_files / "shell.vtu")
    vol.faces, vol.face_tags = vol.faces[:0], vol.face_tags[:0]
    write_mesh(vol, tmp_path / "nofaces.vtu")
    r = cli("-q", "extract", tmp_path / "nofaces.vtu", "-o", tmp_path / "e.vtp")
    assert r.code == 2
    assert "no boundary faces" in _one_error_line(r.err, "nofaces.vtu")


def test_19_quiet_silences_open3d(tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    write_mesh(generate("lv-open"), tmp_path / "lv.vtp")
    write_mesh(generate("atrium-open"), tmp_path / "at.vtp")
    args = ["connect", "harmonic", tmp_path / "lv.vtp", tmp_path / "at.vtp", "--registration", "icp", "--global",
            "--size", "1.5", "-o", tmp_path / "h.vtp"]
    loud = _cardiomesh(*args)
    assert "Open3D WARNING" in loud.stdout + loud.stderr  # the case really makes Open3D warn
    quiet = _cardiomesh("-q", *args)
    assert quiet.stdout == "" and quiet.stderr == ""


# ---------------------------------------------------------------- 15 determinism per engine


def test_15_conforming_tetmesh_and_remesh_are_deterministic_per_thread_count(tmp_path, shell_files):
    for name, args in (("c1", ["tetmesh", "--engine", "conforming", "--threads", "1"]),
                       ("c2", ["tetmesh", "--engine", "conforming", "--threads", "2"]),
                       ("r", ["remesh", "--size", "2"])):
        ext = ".vtp" if args[0] == "remesh" else ".vtu"
        outs = []
        for k in range(2):  # separate processes: no state carried between the runs
            target = tmp_path / f"{name}{k}{ext}"
            _cardiomesh("-q", args[0], shell_files / "shell.vtp", *args[1:], "-o", target)
            outs.append(target.read_bytes())
        assert outs[0] == outs[1], name


def test_15_tetwild_says_it_is_not_deterministic(cli, tmp_path, shell_files):
    r = cli("-q", "tetmesh", shell_files / "shell.vtp", "--engine", "tetwild", "-o", tmp_path / "t.vtu")
    assert r.code == 0, r.err
    side = json.loads((tmp_path / "t.vtu.json").read_text())
    assert side["provenance"]["engine"] == "tetwild" and side["provenance"]["deterministic"] is False
    assert cli("-q", "tetmesh", shell_files / "shell.vtp", "--engine", "conforming", "-o", tmp_path / "c.vtu").code == 0
    assert json.loads((tmp_path / "c.vtu.json").read_text())["provenance"]["deterministic"] is True
    helptext = " ".join(cli("tetmesh", "--help").out.split())
    assert "tetwild does not" in helptext and "even with --threads 1" in helptext


# ---------------------------------------------------------------- README "Conventions"


def test_readme_conventions_state_what_the_tests_check():
    """The numbers and names the Conventions section states are the code's (the behaviour
    behind each sentence is tested above and in test_fuzz_commands.py)."""
    from conftest import ROOT
    from cardiomesh_cli import budget, pipeline
    from cardiomesh_cli.io import TMP_PREFIX as CODE_TMP_PREFIX
    from cardiomesh_cli.provenance import OUTPUT_PLACEHOLDER

    assert CODE_TMP_PREFIX == TMP_PREFIX

    text = (ROOT / "README.md").read_text()
    conv = " ".join(text[text.index("## Conventions"):text.index("## Formats")].split())
    assert f"default {budget.DEFAULT_MAX_ELEMENTS // 1_000_000} million" in conv
    assert f"larger than {pipeline.MAX_SPEC_BYTES >> 20} MB" in conv
    assert f"more than {pipeline.MAX_SPEC_NODES:,}".replace(",", " ") in conv
    assert f"`{TMP_PREFIX}PID-…-NAME`" in conv
    assert f"the output as `{OUTPUT_PLACEHOLDER}`" in conv
    assert '"deterministic": false' in conv and "even with `--threads 1`" in conv
    for command in ("remesh", "tetmesh", "sample", "connect boolean", "refine", "tethex --rbs"):
        assert f"`{command}`" in conv
    assert "exactly one line `error: …`" in conv and "Open3D" in conv


def test_14_a_saved_picture_of_a_pipeline_has_a_sidecar_that_matches_it(cli, tmp_path, tube_vtp):
    from cardiomesh_cli.options import sidecar_matches

    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - id: pic\n    run: render\n    in: {tube_vtp}\n    save: wall.png\n")
    r = cli("-q", "run", spec, "-o", tmp_path / "out")
    assert r.code == 0, r.err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["wall.png", "wall.png.json"]
    assert sidecar_matches(tmp_path / "out" / "wall.png") is True


def test_12_a_killed_writer_left_as_a_zombie_counts_as_gone(tmp_path):
    """A writer killed while its parent does not reap it stays a zombie; its stale
    temporary is still removed by the next write into the folder (kill(pid, 0) alone
    would call it alive)."""
    import signal
    import subprocess

    from cardiomesh_cli.io import TMP_PREFIX, _pid_alive, remove_stale_temporaries

    p = subprocess.Popen(["sleep", "60"])
    try:
        assert _pid_alive(p.pid)
        os.kill(p.pid, signal.SIGKILL)
        deadline = time.time() + 10
        while _pid_alive(p.pid) and time.time() < deadline:
            time.sleep(0.01)
        assert not _pid_alive(p.pid)  # a zombie: killed, not yet reaped
        stale = tmp_path / f"{TMP_PREFIX}{p.pid}-abc-out.vtu"
        stale.write_bytes(b"partial")
        old = time.time() - 3600
        os.utime(stale, (old, old))
        assert remove_stale_temporaries(tmp_path) == [stale] and not stale.exists()
    finally:
        p.wait()
    assert _pid_alive(os.getpid())
