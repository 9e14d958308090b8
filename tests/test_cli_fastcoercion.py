"""The CLI's option values without pydantic (cli._FastCoercion, issue 16): for every
value, the fast path gives what Typer's own pydantic coercion gives (the same value of
the same type, or the same error message), and a command that takes plain values
never imports pydantic."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Annotated, Optional

import pytest
import typer
import typer.main
from hypothesis import given
from hypothesis import strategies as st
from typer._click import Context
from typer._coercion import build_runtime_param

from cardiomesh_cli.cli import _FastCoercion, fast_coercion


def _command():
    app = typer.Typer()

    @app.command()
    def cmd(
        path: Annotated[Path, typer.Argument()],
        name: Annotated[Optional[str], typer.Option("--name")] = None,
        x: Annotated[float, typer.Option("--x")] = 1.0,
        n: Annotated[int, typer.Option("--n")] = 3,
        m: Annotated[int, typer.Option("--m", min=1, max=1000)] = 5,
        f: Annotated[float, typer.Option("--f", min=0.0)] = 0.5,
        flag: Annotated[Optional[bool], typer.Option("--flag")] = None,
        many: Annotated[Optional[list[str]], typer.Option("--many")] = None,
        existing: Annotated[Optional[Path], typer.Option("--existing", exists=True, dir_okay=False)] = None,
        pair: Annotated[Optional[tuple[float, float]], typer.Option("--pair")] = None,
    ):
        pass

    return fast_coercion(typer.main.get_command(app))


CMD = _command()
PARAMS = {p.name: p for p in CMD.params}


def _outcome(runtime, param, value):
    ctx = Context(CMD)
    try:
        out = runtime.coerce(value, param=param, ctx=ctx)
        return ("ok", type(out).__name__, out)
    except Exception as exc:  # BadParameter
        return ("error", type(exc).__name__, exc.format_message() if hasattr(exc, "format_message") else str(exc))


def _same(name, value):
    param = PARAMS[name]
    assert isinstance(param._runtime_param, _FastCoercion)
    fast = _outcome(param._runtime_param, param, value)
    slow = _outcome(build_runtime_param(param.type_descriptor), param, value)
    if fast[0] == "ok" and isinstance(fast[2], float) and fast[2] != fast[2]:
        assert slow[0] == "ok" and slow[2] != slow[2]  # nan
    else:
        assert fast == slow, (name, value)


def test_every_plain_parameter_gets_the_fast_path():
    for name, param in PARAMS.items():
        assert isinstance(param._runtime_param, _FastCoercion), name


NUMBERS = st.one_of(
    st.from_regex(r"\A[+-]?[0-9]{0,25}(\.[0-9]{0,6})?([eE][+-]?[0-9]{1,3})?\Z"),
    st.sampled_from(["", " 2 ", "1_000", "inf", "-inf", "nan", "infinity", "0x10", ".5", "5.", "+3", "1.0", "007",
                     "1e400", "-0", "٣", "2147483648", "99999999999999999999999", "1e", "--1", "+-1", "\u00a01"]),
    st.text(max_size=8),
    st.floats(allow_nan=False), st.integers(-10 ** 20, 10 ** 20),
)


@given(NUMBERS)
def test_numbers_as_typer_reads_them(value):
    for name in ("x", "n", "m", "f"):
        _same(name, value)


@given(st.one_of(st.text(max_size=12), st.sampled_from(["", "-", "a//b", "./x.vtp", "~/x", " x ", "\udcff.vtp",
                                                        "a\x00b"])))
def test_text_and_paths_as_typer_reads_them(value):
    for name in ("name", "path"):
        _same(name, value)


def test_checked_paths_flags_and_lists(tmp_path):
    f = tmp_path / "m.vtp"
    f.write_text("x")
    for value in (str(f), str(tmp_path), str(tmp_path / "missing.vtp"), "./" + str(f)):
        _same("existing", value)
    for value in (True, False, None, "yes"):
        _same("flag", value)
    for value in ((), ("a", "b"), ["a"], "ab", ("\udcff",)):
        _same("many", value)
    for value in (None, ("1", "2.5"), ("1", "x"), ("inf", "-1e3"), (1.0, 2)):  # left out: fast; given: Typer's
        _same("pair", value)


@pytest.mark.parametrize("argv", [["convert", "IN", "OUT.vtp", "--force", "-q"], ["--help"],
                                  ["tag", "constant", "IN", "-o", "OUT.vtp", "-q"]])
def test_plain_commands_never_import_pydantic(tmp_path, argv, data_dir):
    argv = [str(data_dir / "lv_ellipsoid_wall.vtp") if a == "IN" else str(tmp_path / a) if a.endswith(".vtp") else a
            for a in argv]
    code = ("import sys\nfrom cardiomesh_cli.cli import main\nrc = main(%r)\n"
            "print(rc, 'pydantic' in sys.modules)" % (argv,))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.strip().splitlines()[-1] == "0 False", r.stdout + r.stderr
