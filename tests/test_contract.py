"""The plugin contract (cardiomesh_cli/plugin.py): what a plugin declares is what the
framework enforces, once: inputs when they are loaded, outputs before they are saved;
every declared field does something."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import icosphere

from cardiomesh_cli import Plugin, Surface
from cardiomesh_cli.errors import MeshError, OutputRefused
from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.registry import LoadedPlugin, command_function, discover, resolve_function


def _closed(tmp_path, name="ball.vtp"):
    p, t = icosphere(10.0, 2)
    path = tmp_path / name
    write_mesh(Surface(p, t, np.ones(len(t), np.int32)), path)
    return path


def _open(tmp_path, name="cup.vtp"):
    p, t = icosphere(10.0, 2)
    path = tmp_path / name
    write_mesh(Surface(p, t[1:], np.ones(len(t) - 1, np.int32)), path)
    return path


def _copy_command(input: str, output: str, drop: int = 0):
    """Copy a surface; ``drop`` removes that many triangles (to break the output)."""
    from cardiomesh_cli.options import load_surface, save

    s = load_surface(input)
    if drop:
        s = Surface(s.points, s.triangles[drop:], s.tags[drop:])
    save(s, output, inputs=[input])


CLOSED_COPY = Plugin(path="test.copy", summary="Copy a closed surface.", command=_copy_command,
                     function="cardiomesh_cli.io:read_mesh",
                     requires={"input": ("surface", "finite", "closed")}, guarantees={"output": ("closed",)},
                     meta={"homepage": "https://example.org"})


def test_declared_input_requirements_are_checked_when_the_input_is_loaded(tmp_path):
    run = command_function(CLOSED_COPY)
    out = tmp_path / "out.vtp"
    run(input=str(_closed(tmp_path)), output=str(out))
    assert read_mesh(out).n_cells == 320
    cup = _open(tmp_path)
    with pytest.raises(MeshError) as e:
        run(input=str(cup), output=str(tmp_path / "out2.vtp"))
    assert str(cup) in e.value.one_line() and e.value.exit_code == 2
    assert not (tmp_path / "out2.vtp").exists()


def test_declared_output_guarantees_are_checked_before_the_output_is_written(tmp_path):
    run = command_function(CLOSED_COPY)
    out = tmp_path / "broken.vtp"
    with pytest.raises(OutputRefused) as e:
        run(input=str(_closed(tmp_path)), output=str(out), drop=3)
    assert str(out) in e.value.one_line() and "result not written" in e.value.one_line()
    assert not out.exists()
    # the same body without the contract (a library call) writes the open surface
    _copy_command(str(_closed(tmp_path, "b2.vtp")), str(out), drop=3)
    assert read_mesh(out).n_cells == 317


def test_the_contract_is_active_only_while_its_command_runs(tmp_path):
    from cardiomesh_cli.options import load_surface
    from cardiomesh_cli.plugin import active

    with pytest.raises(MeshError):
        command_function(CLOSED_COPY)(input=str(_open(tmp_path)), output=str(tmp_path / "x.vtp"))
    assert active() is None
    assert load_surface(_open(tmp_path, "cup2.vtp")).n_cells == 319  # default checks only


def test_a_declared_kind_is_enforced(tmp_path):
    from cardiomesh_cli.errors import InputError

    vol = tmp_path / "tets.vtu"
    write_mesh(_tets(), vol)
    with pytest.raises(InputError) as e:
        command_function(CLOSED_COPY)(input=str(vol), output=str(tmp_path / "o.vtp"))
    assert "needs a triangle surface" in e.value.one_line() and str(vol) in e.value.one_line()


def _tets():
    from cardiomesh_cli import VolumeMesh

    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    return VolumeMesh(p, np.array([[0, 1, 2, 3]]), "tetra", np.ones(1, np.int32))


def test_a_minimal_plugin_declares_path_summary_and_command_only(tmp_path):
    """A third party's plugin with nothing but path, summary and command loads, runs with
    the default input checks, and shows up in the app."""
    from cardiomesh_cli.cli import build_app

    minimal = Plugin(path="test.minimal", summary="Copy a surface.", command=_copy_command)
    minimal.validate()
    assert minimal.inputs == ("input",) and minimal.outputs == ("output",)
    assert minimal.function_name is None and minimal.requires == {} and minimal.guarantees == {}
    out = tmp_path / "o.vtp"
    command_function(minimal)(input=str(_open(tmp_path)), output=str(out))  # open is fine: nothing declared
    assert read_mesh(out).n_cells == 319
    rec = LoadedPlugin("test.minimal", "x", "1", "x:plugin", plugin=minimal)
    import typer.main

    cmd = typer.main.get_command(build_app(["test"], records=[rec]))
    assert "minimal" in cmd.commands["test"].commands


def test_a_declaration_that_contradicts_its_command_fails_to_load():
    for bad in (dict(requires={"surface": ("surface",)}),       # not a parameter
                dict(guarantees={"input": ("closed",)}, outputs=("output",)),  # not an output
                dict(requires={"input": ("closed", "surface")}),  # kind not first
                dict(function="no colon here")):
        with pytest.raises(ValueError):
            Plugin(path="t.bad", summary="s", command=_copy_command, **bad).validate()


def _builtins():
    return [r for r in discover(None) if r.value.startswith("cardiomesh_plugins.")]


def test_every_builtin_declaration_is_valid_and_its_function_resolves():
    from cardiomesh_cli.validate import ALL_REQUIREMENTS

    for rec in _builtins():
        p = rec.plugin
        assert p is not None, rec.error
        assert p.function is not None, f"{rec.name}: no function"
        fn = resolve_function(p.function_name)
        assert callable(fn) and fn is p.resolve_function(), rec.name
        assert resolve_function(rec.name) is fn
        words = [w for ws in p.requires.values() for w in ws] + [w for ws in p.guarantees.values() for w in ws]
        unknown = [w for w in words if w not in ALL_REQUIREMENTS and w not in ("surface", "volume", "mesh")]
        assert not unknown, f"{rec.name}: unknown requirement {unknown}"


def test_volume_guarantees_match_the_volume_checks():
    from cardiomesh_cli.plugin import VOLUME_GUARANTEES
    from cardiomesh_cli.validate import VOLUME_OUTPUT_REQUIREMENTS

    assert tuple(VOLUME_GUARANTEES) == tuple(VOLUME_OUTPUT_REQUIREMENTS)


def test_plugins_json_shows_the_contract(cli):
    r = cli("plugins", "--json")
    assert r.code == 0
    rows = {row["entry_point"]: row for row in json.loads(r.out)}
    b = rows["connect.boolean"]
    assert b["function"] == "cardiomesh_plugins.connect_boolean:connect_boolean"
    assert b["inputs"]["surface1"][0] == "surface" and "closed" in b["inputs"]["surface1"]
    assert "no_self_intersections" in b["outputs"]["output"]
    from cardiomesh_cli.api import _TABLE

    assert rows["tag.draw"]["function"] == ":".join(_TABLE["tag_draw"])
    assert set(rows["tag.draw"]["inputs"]) == {"input", "loop"}
    assert all(row["meta"] == {} for row in rows.values() if row["status"] == "ok")


def test_group_help_comes_from_the_groups_plugins(cli):
    from cardiomesh_cli.registry import group_help

    recs = discover(None)
    assert group_help(recs, ("tag",))[0] == "Create tags on a surface (surface-tagger)."
    r = cli("connect", "--help")
    assert r.code == 0 and "Join surfaces or volume meshes" in r.out
    for sub in ("boolean", "harmonic", "meshes", "surfaces"):
        assert sub in r.out
    fake = LoadedPlugin("new.cmd", "x", "1", "x:p", plugin=Plugin(path="new.cmd", summary="s", command=_copy_command))
    assert group_help([fake], ("new",))[0] == "Commands in the 'new' group (from plugins)."
