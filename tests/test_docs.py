"""Documentation checked against the code: docs/commands.md is the commands' current
--help, every command says what it does, every option explains itself, and every
option that takes a length says in which unit."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT

from cardiomesh_cli import docs

COMMANDS_MD = ROOT / "docs" / "commands.md"


@pytest.fixture(scope="module")
def documented():
    return docs.collect()


def _commands(documented):
    return [d for d in documented if not d.is_group]


def test_commands_md_is_current():
    committed = COMMANDS_MD.read_text(encoding="utf-8") if COMMANDS_MD.exists() else ""
    assert committed == docs.render(), "docs/commands.md is stale: run `make docs` and commit it"


def test_the_reference_does_not_depend_on_the_terminal(tmp_path):
    """Generated in another process with a narrow terminal and colours forced: same text."""
    env = dict(os.environ, COLUMNS="37", LINES="10", FORCE_COLOR="1", TERM="xterm-256color")
    out = tmp_path / "commands.md"
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli.docs", "-o", str(out)], env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = out.read_text(encoding="utf-8")
    assert text == docs.render()
    assert "\x1b" not in text
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli.docs", "--check", "-o", str(out)], env=env)
    assert r.returncode == 0
    out.write_text(text.replace("Usage:", "Use:", 1), encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli.docs", "--check", "-o", str(out)], env=env,
                       capture_output=True, text=True)
    assert r.returncode == 1 and "make docs" in r.stderr


def test_every_registered_builtin_command_is_in_the_reference(documented):
    from cardiomesh_cli.registry import discover

    builtins = {tuple(r.plugin.parts) for r in discover(None)
                if r.plugin is not None and r.value.startswith(docs.BUILTIN_PREFIX)}
    assert {d.path for d in _commands(documented)} == builtins
    text = COMMANDS_MD.read_text(encoding="utf-8")
    for path in builtins:
        assert f"\n## cardiomesh {' '.join(path)}\n" in text
        assert f"Usage: cardiomesh {' '.join(path)} " in text
    assert text.startswith("<!-- Generated") and "make docs" in text.split("-->")[0]


def test_every_command_has_a_summary_line(documented):
    for d in documented:
        assert d.summary, f"{d.title}: no summary line"
        assert "\n" not in d.summary and len(d.summary) <= 120, f"{d.title}: the summary is not one short line"
        # the long help starts with a sentence of its own, after the usage line
        body = d.help_text.split("\n\n", 1)[1].strip()
        assert body and not body.startswith(("Arguments:", "Options:")), f"{d.title}: no help text"


def test_every_option_has_help_text(documented):
    missing = [f"{d.title} {o.signature}" for d in documented for o in d.options if not o.help.strip()]
    assert not missing, f"options without help text: {missing}"


UNIT = re.compile(r"\bmm\b|file units|units of the file|file's units", re.I)
#: words that say an option's value is a length (or a point, made of lengths)
LENGTH_WORDS = re.compile(r"\b(length|lengths|distance|radius|thickness|size|hausdorff|translat\w*|"
                          r"gap|edge|X,Y,Z)\b", re.I)
#: an option whose help states another unit (a ratio, a count, the units of an array) is not a length
OTHER_UNIT = re.compile(r"dimensionless|\bratio\b|\bfraction\b|\bfactor\b|\bunits of f\b|\bunits:|"
                        r"\bpixels?\b|\bdegrees?\b|\bpasses\b|\bthreads\b", re.I)
#: options whose values are numbers or coordinates (names, tags, paths and choices are not lengths)
NUMERIC = re.compile(r"<(float|int)[^>]*>|X,Y,Z|\bLENGTH\b|\bFACTOR\b")  # (metavars of checked numbers)


def length_options(documented):
    for d in _commands(documented):
        for o in d.options:
            if not o.takes_value or "<path>" in o.signature or not NUMERIC.search(o.signature + " " + o.help):
                continue  # flags, and files (whose contents carry their own units)
            if "<int" in o.signature and not re.search(r"X,Y,Z", o.help):
                continue  # counts, tags and thread numbers
            if UNIT.search(o.help) or (LENGTH_WORDS.search(o.help) and not OTHER_UNIT.search(o.help)):
                yield d, o


def test_length_options_are_recognised(documented):
    found = {(d.title, o.names[0]) for d, o in length_options(documented)}
    # a few that must be seen as lengths, so that the check below means something
    for want in [("cardiomesh connect boolean", "--size"), ("cardiomesh connect boolean", "--clip-distance"),
                 ("cardiomesh remesh", "--hausdorff"), ("cardiomesh size array", "--min"),
                 ("cardiomesh thicken", "--min"), ("cardiomesh tag harmonic-array", "--radius")]:
        assert want in found, want
    # and a few that are not
    for not_length in [("cardiomesh remesh", "--gradation"), ("cardiomesh size array", "--beta"),
                       ("cardiomesh thicken", "--tolerance"), ("cardiomesh connect meshes", "--threads")]:
        assert not_length not in found, not_length


def test_every_length_option_names_its_unit(documented):
    missing = [f"{d.title} {o.signature}: {o.help}" for d, o in length_options(documented) if not UNIT.search(o.help)]
    assert not missing, "length options whose help does not say mm or file units:\n" + "\n".join(missing)


def test_readme_format_table_is_generated_from_the_format_registry():
    from cardiomesh_cli.io import formats

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert formats.README_START in text and formats.README_END in text
    assert formats.replace_between_markers(text) == text, \
        "README's format table is stale: run python -m cardiomesh_cli.io.formats --update README.md"
    for f in formats.FORMATS.values():
        assert f"| {f.name} | `{f.extension}`" in text


def test_convert_help_lists_every_registered_format(documented):
    from cardiomesh_cli.io import formats

    convert = next(d for d in documented if d.path == ("convert",))
    flat = " ".join(convert.help_text.split())
    for f in formats.FORMATS.values():
        assert f"{' '.join(f.extensions)}: {f.name};" in flat, f.name
    assert formats.extensions_text() in flat
