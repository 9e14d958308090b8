"""Algorithms and kernels name their own parameters in errors; only the command layer
(``options.reporting`` -> ``CardiomeshError.as_command``) turns them into options."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.errors import InputError, MeshError
from cardiomesh_cli.options import reporting

PKG = Path(__file__).resolve().parents[1] / "cardiomesh_cli"
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
#: a whole command quoted as an example ('cardiomesh remesh --size H') may name its options
EXAMPLE = re.compile(r"'cardiomesh [^']*'")


def _literal_text(node) -> str | None:
    """The text of a str literal or f-string, each formatted part standing as "x"
    (so that f"--{what}" counts as naming an option)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "x" for v in node.values)
    return None


def _error_texts(path: Path):
    """(line, text) of every message and hint given to an ``...Error(...)`` call."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if not name.endswith("Error"):
            continue
        texts = [node.args[0]] if node.args else []
        texts += [k.value for k in node.keywords if k.arg in ("message", "hint")]
        for t in texts:
            for part in ([t.body, t.orelse] if isinstance(t, ast.IfExp) else [t]):
                text = _literal_text(part)
                if text is not None:
                    yield node.lineno, text


def test_algorithms_and_kernels_name_no_option():
    """An error raised by an algorithm or a kernel names the function's parameter
    (``param=``), never a command-line ``--flag``: the flag is the command's business."""
    found = []
    for sub in ("algorithms", "kernels"):
        for path in sorted((PKG / sub).rglob("*.py")):
            for line, text in _error_texts(path):
                if FLAG.search(EXAMPLE.sub("", text)):
                    found.append(f"{path.relative_to(PKG.parent)}:{line}: {text!r}")
    assert not found, "errors naming a command-line option:\n" + "\n".join(found)


def test_the_scan_sees_a_flag(tmp_path):
    """The scan above is not vacuous: it finds a flag in a message and in a hint."""
    probe = tmp_path / "probe.py"
    probe.write_text('raise InputError(f"--size {s} bad")\nraise MeshError("x", hint="try --engine tetwild")\n'
                     'raise InputError("size bad", param="size")\nraise InputError(f"ring", hint=f"--{what} L")\n',
                     encoding="utf-8")
    assert [FLAG.search(t) is not None for _, t in _error_texts(probe)] == [True, False, True, False, False, True]


def test_as_command_maps_parameters_to_options():
    e = InputError("size 0 must be a positive length", param="size")
    assert e.as_command("in.vtp").one_line() == "in.vtp: --size 0 must be a positive length"
    # a mapping where the option's name differs; a file already named is kept
    e = InputError("minimum must be positive (got 0)", "a.vtu", param="minimum")
    assert e.as_command("b.vtu", {"minimum": "--min"}).one_line() == "a.vtu: --min must be positive (got 0)"
    # several parameters, named in backquotes after the start, in the message and the hint
    e = InputError("iterations 3 needs the thickness recomputed", hint="give `internal`/`external`",
                   param=("iterations", "internal", "external"))
    assert e.as_command().one_line() == "--iterations 3 needs the thickness recomputed (give --internal/--external)"
    # an ordinary word that happens to be a parameter's name is left alone
    e = InputError("give the arrays to extend with `arrays` A,B", param="arrays")
    assert e.as_command().message == "give the arrays to extend with --arrays A,B"
    # only the whole name at the start: "tags1: ..." is not parameter "tags"
    assert InputError("tags1: none", param="tags").as_command().message == "tags1: none"
    # the exception class survives (MeshError stays MeshError)
    assert type(MeshError("size 1 too large", param="size").as_command("x")) is MeshError


def test_two_input_errors_name_the_right_file():
    """An algorithm with two mesh inputs names the one an error is about by its
    parameter (``s2``); the command layer turns that into the second file, and a
    mesh parameter in backquotes into its file name."""
    e = MeshError("nothing of this surface is kept", param="s2")
    files = {"s1": "epi.vtp", "s2": "endo.vtp"}
    assert e.as_command("epi.vtp", None, files).one_line() == "endo.vtp: nothing of this surface is kept"
    e = MeshError("the surfaces do not intersect (`s2` lies inside)", param="s1")
    assert e.as_command("epi.vtp", None, files).one_line() == "epi.vtp: the surfaces do not intersect (endo.vtp lies inside)"
    # a parameter and a mesh together: the option for the one, the file for the other
    e = MeshError("clip_distance 9 removes all of this surface's kept part", param=("clip_distance", "s2"))
    assert e.as_command("epi.vtp", None, files).one_line() == "endo.vtp: --clip-distance 9 removes all of this surface's kept part"
    # without a command (the Python API) the message names the parameter
    assert e.one_line() == "clip_distance 9 removes all of this surface's kept part"


def test_connect_names_the_second_file(tmp_path, capsys):
    """End to end: the ring error of a closed second surface names the second file."""
    from cardiomesh_cli.cli import main
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    open_ = tmp_path / "open.vtp"
    closed = tmp_path / "closed.vtp"
    write_mesh(generate("lv-open"), open_)
    write_mesh(generate("lv-epi"), closed)
    rc = main(["connect", "surfaces", str(open_), str(closed), "-o", str(tmp_path / "o.vtp")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"error: {closed}: no boundary ring") and "--ring2" in err[0], err


def test_reporting_is_the_one_place():
    with pytest.raises(InputError) as info:
        with reporting("in.vtp", sigma="--value", value_range="--range"):
            raise InputError("sigma (or `value_range`) is required", param=("sigma", "value_range"))
    assert str(info.value) == "in.vtp: --value (or --range) is required"


@pytest.mark.parametrize("args, expected", [
    (["size", "combine", "{surf}", "--term", "f:gamma=oops"], "{surf}: --term 'f:gamma=oops': gamma='oops' is not a number"),
    (["size", "combine", "{surf}", "--term", "f:gamma=1", "--tags", "1"],
     "{surf}: --tags needs an existing point array 'h' to keep outside the tags "
     "(run once without --tags first (e.g. size constant) to initialise it)"),
    (["tag", "simple-array", "{surf}", "--array", "f", "--range", "1", "0"],
     "{surf}: --range 1 0: the first value must be below the second"),
    (["tag", "simple-array", "{surf}", "--array", "f"], "{surf}: --value (or --range) is required"),
    (["transform", "{surf}", "--align-ring", "R1", "--to", "0,0,0:0,0,1"],
     "{surf}: no boundary ring to select for --align-ring (the surface is closed)"),
    (["thicken", "{surf}", "--array", "t", "--min", "1", "--internal", "1"],
     "{surf}: give both --internal and --external to recompute the thickness"),
    (["thicken", "{surf}", "--array", "t", "--min", "1", "--iterations", "3"],
     "{surf}: --iterations 3 needs the thickness recomputed after each pass "
     "(give the wall tags with --internal/--external (as for 'cardiomesh thickness'))"),
])
def test_commands_show_the_option_and_the_file(tmp_path, cli, sphere_surface, args, expected):
    """What the user sees: the option (not the parameter) and the input file."""
    from cardiomesh_cli.io import write_mesh

    surf = tmp_path / "s.vtp"
    s = sphere_surface
    s.point_data["f"] = s.points[:, 2].copy()
    s.point_data["t"] = 1.0 + np.abs(s.points[:, 2])
    write_mesh(s, surf)
    files = {"surf": surf, "mesh": tmp_path / "m.vtu"}
    r = cli(*[a.format(**files) for a in args] + ["-o", tmp_path / "out.vtp"])
    assert r.code == 2
    lines = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and lines[0] == "error: " + expected.format(**files), r.err
