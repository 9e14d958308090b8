"""Fuzz every registered command (issue 15): found through the registry, so a new plugin
is covered without editing this file.  Each example gives the command broken or valid
inputs (generated here) and random values for its options, and asserts the shared
contract (every command):

* exit 0 or 2 (never 1, never a crash);
* on exit 2, one ``error:`` line on stderr, naming a file or the offending option;
* no partial or stray file in the output folder (only OUT and its sidecar, on success);
* the inputs are unchanged.

Derandomized (conftest's profile) and bounded: a few examples per command, sizes held
by ``--max-elements``, about a minute in all.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from cmdargs import MINIMAL, registered

COMMANDS = registered()
EXAMPLES = 15
#: keeps every example small: a budget far above what the test inputs make at sane sizes
MAX_ELEMENTS = "300000"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """Input files: a few valid meshes and the broken kinds the adversarial pass used."""
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.samples import generate
    from conftest import icosphere

    d = tmp_path_factory.mktemp("fuzz_inputs")
    v, f = icosphere(6.0, 2)
    tags = np.where(v[f].mean(axis=1)[:, 2] > 0, 1, 2).astype(np.int32)
    sphere = Surface(v, f, tags)
    sphere.point_data["f"] = v[:, 2].copy()
    write_mesh(sphere, d / "sphere.vtp")
    write_mesh(generate("tube", size=4.0), d / "tube_open.vtp")
    assert main(["-q", "tetmesh", str(d / "sphere.vtp"), "--engine", "conforming", "-o", str(d / "ball.vtu")]) == 0
    assert main(["-q", "rings", str(d / "tube_open.vtp"), "-o", str(d / "rings.vtp")]) == 0
    bad = sphere.copy()
    bad.points[3] = np.nan
    write_mesh(bad, d / "nan_coords.vtp")
    degen = sphere.copy()
    a, b, c = degen.triangles[7]
    degen.points[c] = (degen.points[a] + degen.points[b]) / 2
    write_mesh(degen, d / "degenerate.vtp")
    fin = Surface(np.vstack([v, [[0, 0, 20.0]]]), np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]]),
                  np.ones(len(f) + 1, np.int32))
    write_mesh(fin, d / "nonmanifold.vtp")
    rng = np.random.default_rng(15)
    (d / "random_bytes.vtp").write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    (d / "empty.vtu").write_bytes(b"")
    full = (d / "ball.vtu").read_bytes()
    (d / "truncated.vtu").write_bytes(full[: len(full) // 2])
    (d / "pipeline.yaml").write_text("steps:\n  - run: transform\n    in: sphere.vtp\n    with: {scale: nan}\n")
    files = sorted(p for p in d.iterdir() if not p.name.endswith(".json"))
    return files


VALUES = {
    "float": st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e-9", "1e300", "0.5", "2", "7.5", "abc"]),
    "int": st.sampled_from(["-1", "0", "1", "2", "3", "7", "2147483648", "-2147483649", "x"]),
    "str": st.sampled_from(["", "1", "2", "1,2", "abc", "f", "R1", "near:nan,0,0", "near:0,0,6", "1;2", "../x",
                            "5,6,7", "0,0,1", "x=1", "nan", "h", "auto", "tag:1"]),
}


def _is_argument(p) -> bool:
    return getattr(p, "param_type_name", "") == "argument"


def _flag(p) -> str:
    longs = [o for o in p.opts if o.startswith("--")]
    return longs[0] if longs else p.opts[0]


def _value_strategy(p):
    d = p.type_descriptor
    if d.is_choice and d.choices:
        names = [getattr(c, "value", c) for c in d.choices]
        return st.sampled_from([str(n) for n in names] + ["bogus"])
    bare = str(p.bare_type()).lower()
    if "float" in bare:
        return VALUES["float"]
    if "int" in bare:
        return VALUES["int"]
    return VALUES["str"]


@st.composite
def command_lines(draw, plugin, cmd, files, outdir: Path):
    """argv for one example, the output path and the input files it names."""
    argv = list(plugin.parts)
    used: list[Path] = []
    output = None
    ext_for = {"render": ".png", "report": ".html"}
    for p in cmd.params:
        if p.name in plugin.outputs:
            ext = ext_for.get(plugin.path, draw(st.sampled_from([".vtp", ".vtu", ".msh"])))
            output = outdir / f"out{ext}"
            argv += [str(output)] if _is_argument(p) else [_flag(p), str(output)]
        elif p.name in plugin.inputs:
            f = draw(st.sampled_from(files))
            used.append(f)
            if _is_argument(p) and (p.nargs or 1) < 0:
                argv += [str(f)]
            else:
                argv += [str(f)] if _is_argument(p) else [_flag(p), str(f)]
        elif _is_argument(p):
            if p.required or draw(st.booleans()):
                argv.append(draw(VALUES["str"]))
        elif p.name in ("help",):
            continue
        elif p.name == "max_elements":
            argv += [_flag(p), MAX_ELEMENTS]
        elif getattr(p, "is_flag", False):
            if draw(st.integers(0, 3)) == 0:
                argv.append(_flag(p))
        elif p.required or draw(st.integers(0, 2)) == 0:
            n = p.nargs if p.nargs and p.nargs > 1 else 1
            argv += [_flag(p), *(draw(_value_strategy(p)) for _ in range(n))]
    for flag, value in MINIMAL.get(plugin.path, {}).items():
        if flag not in argv and draw(st.booleans()):
            argv += [flag, value]
    return argv, output, used


def _names_something(line: str, argv: list[str], files: list[Path], output: Path | None) -> bool:
    names = {f.name for f in files} | ({output.name} if output else set())
    if any(n in line for n in names):
        return True
    if any(line.startswith(f"error: {Path(a)}:") for a in argv):  # a path given on the line, e.g. '' = '.'
        return True
    flags = [a for a in argv if a.startswith("-")]
    if any(re.search(re.escape(f) + r"\b", line) for f in flags):
        return True
    # the command's own option names (an option that is missing or contradicts another)
    return bool(re.search(r"--[a-z]", line)) or bool(re.search(r"\b[A-Z]{4,}\b", line))  # or NAME, INPUT


@pytest.mark.parametrize("plugin,cmd", COMMANDS, ids=[p.path for p, _ in COMMANDS])
def test_every_command_keeps_the_contract_on_broken_inputs_and_random_options(plugin, cmd, pool, tmp_path_factory, capsys):
    from cardiomesh_cli.cli import main

    before = {f: _sha(f) for f in pool}
    outdir = tmp_path_factory.mktemp(f"fuzz_{plugin.path.replace('.', '_')}")

    @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(data=st.data())
    def example(data):
        for p in list(outdir.iterdir()):
            p.unlink()
        argv, output, used = data.draw(command_lines(plugin, cmd, pool, outdir))
        capsys.readouterr()
        code = main(["-q", *argv])
        cap = capsys.readouterr()
        assert code in (0, 2), (argv, cap.err)
        left = {p.name for p in outdir.iterdir()}
        if code == 2 and plugin.path == "check":  # check reports every unmet requirement
            if "--json" in argv and cap.out.strip():
                import json

                assert json.loads(cap.out)["ok"] is False
            lines = [ln for ln in cap.err.splitlines() if ln.strip()]
            assert all(ln.startswith("error: ") for ln in lines), (argv, cap.err)
            assert all(_names_something(ln, argv, used, output) for ln in lines), (argv, cap.err)
            assert not left
        elif code == 2:
            lines = [ln for ln in cap.err.splitlines() if ln.strip()]
            assert len(lines) == 1 and lines[0].startswith("error: "), (argv, cap.err)
            assert "internal error" not in lines[0]
            assert _names_something(lines[0], argv, used, output), (argv, lines[0])
            assert not left, (argv, left)
        else:
            assert cap.err == "", (argv, cap.err)
            allowed = set()
            if output is not None:
                stem = output.name
                allowed = {stem, stem + ".json"}
            assert left <= allowed or all(n.startswith(output.stem) for n in left), (argv, left)
            assert not [n for n in left if n.startswith(".")], (argv, left)
        assert {f: _sha(f) for f in pool} == before, argv  # inputs unchanged

    example()
