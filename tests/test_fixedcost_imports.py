"""What a command with no algorithm loads (issue 16, fixed cost per command): ``cardiomesh
--help`` and a command's ``--help`` import no numpy, pydantic, rich, meshio, VTK or
scipy (the sample catalog, cardiomesh_cli.samples._CATALOG, says what the generators say,
so listing the commands needs neither); ``convert`` VTP -> VTP loads numpy alone, also
when it prints (rich only on a terminal)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import DATA

from cardiomesh_cli import samples
from cardiomesh_cli.samples.segmentation import SEGMENTATION_PARAMETER_HELP


def test_the_catalog_is_what_the_generators_say():
    live = samples._registry()
    expected = {name: samples._describe_live(name)[len(name) + 2:] for name in live}
    if expected != samples._CATALOG:  # the lines to paste into cardiomesh_cli/samples/__init__.py
        lines = "\n".join(f"    {k!r}:\n        {v!r}," for k, v in expected.items())
        pytest.fail("samples._CATALOG is stale; paste:\n_CATALOG: dict[str, str] = {\n" + lines + "\n}")
    assert list(expected) == list(samples._CATALOG)
    assert samples._SEGMENTATION_PARAMETER_HELP == SEGMENTATION_PARAMETER_HELP
    assert list(samples.PARAMETER_HELP)[-len(SEGMENTATION_PARAMETER_HELP):] == list(SEGMENTATION_PARAMETER_HELP)


def test_samples_mapping_and_lazy_names():
    assert list(samples.SAMPLES) == list(samples._CATALOG) and len(samples.SAMPLES) == len(samples._CATALOG)
    assert "biv-wall" in samples.SAMPLES and "nope" not in samples.SAMPLES
    assert samples.SAMPLES["biv-wall"].name == "biv-wall"
    assert samples.describe("biv-wall") == "biv-wall: " + samples._CATALOG["biv-wall"]
    assert callable(samples.lv_wall) and callable(samples.cubed_sphere) and samples.MIN_QUALITY == 0.3
    assert samples.common.Sample is samples.Sample
    with pytest.raises(AttributeError):
        samples.no_such_name  # noqa: B018


HEAVY = ("numpy", "pydantic", "rich", "meshio", "vtkmodules", "scipy")


@pytest.mark.parametrize("argv", [["--help"], ["sample", "--help"], ["convert", "--help"], ["--version"]])
def test_help_loads_nothing_heavy(argv):
    assert _loaded(argv) == []


def _loaded(argv):
    code = ("import sys\nfrom cardiomesh_cli.cli import main\nrc = main(%r)\n"
            "print(rc, sorted(m for m in %r if m in sys.modules))" % (argv, HEAVY))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    rc, _, mods = r.stdout.strip().splitlines()[-1].partition(" ")
    assert rc == "0", r.stdout[-400:] + r.stderr
    return eval(mods)


@pytest.mark.parametrize("quiet", [True, False])
def test_convert_loads_numpy_alone(tmp_path, quiet):
    argv = ["convert", str(DATA / "biv_wall.vtp"), str(tmp_path / "o.vtp")] + (["-q"] if quiet else [])
    assert _loaded(argv) == ["numpy"]


def test_plain_stderr_is_what_rich_writes(capsys, monkeypatch):
    """Off a terminal, info/warn/step lines are printed as rich would print them."""
    import io

    from rich.console import Console

    from cardiomesh_cli import console

    lines = ["wrote out.vtp", "a [b] :smile-less: text  with   spaces", "ünïcode ✓"]
    monkeypatch.setattr(console, "_console", None)
    console.set_quiet(False)
    for ln in lines:
        console.info(ln)
        console.warn(ln)
    plain = capsys.readouterr().err
    buf = io.StringIO()
    monkeypatch.setattr(console, "_console", Console(file=buf, highlight=False, soft_wrap=True))
    for ln in lines:
        console.info(ln)
        console.warn(ln)
    assert plain == buf.getvalue()
