"""The command reference ``docs/commands.md``, generated from every command's ``--help``.

Commands are found through the plugin registry, exactly as ``cardiomesh`` finds them, so
an installed third-party plugin appears too with ``--all``.  The committed file holds the
built-in commands only (the default).  The text does not depend on the terminal: the
help is laid out at a fixed width, in plain text (no colour, no markup).

Regenerate with ``make docs`` or ``python -m cardiomesh_cli.docs -o docs/commands.md``;
``tests/test_docs.py`` fails when the committed file is stale.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

#: columns of the help text in the generated file (fixed: the file must not depend on the terminal)
WIDTH = 100
#: where the reference lives in the repository
DEFAULT_OUTPUT = Path("docs") / "commands.md"
BUILTIN_PREFIX = "cardiomesh_plugins."

HEADER = """\
<!-- Generated from the commands' --help by `make docs`
     (python -m cardiomesh_cli.docs -o docs/commands.md). Do not edit by hand:
     tests/test_docs.py fails when this file is stale. -->

# Command reference

Every command of cardiomesh with its `--help`, as `cardiomesh CMD --help` prints it.
Lengths are in the units of the input file (usually mm). Installed third-party commands
are not listed here: `python -m cardiomesh_cli.docs --all` includes them.
"""


@dataclass
class OptionDoc:
    """One option as ``--help`` shows it."""

    names: tuple[str, ...]  #: e.g. ("-o", "--output")
    signature: str  #: the left column of --help, e.g. "--size <float>"
    help: str  #: the help text, without the [default: ...] suffix click adds
    takes_value: bool


@dataclass
class CommandDoc:
    """One command or group: its path, one-line summary and rendered ``--help``."""

    path: tuple[str, ...]  #: () for the root
    summary: str
    help_text: str
    is_group: bool
    distribution: str = "cardiomesh"
    options: list[OptionDoc] = field(default_factory=list)

    @property
    def title(self) -> str:
        return " ".join(("cardiomesh",) + self.path)

    @property
    def anchor(self) -> str:
        return self.title.replace(" ", "-").lower()


def _records(include_third_party: bool):
    from .registry import discover

    recs = [r for r in discover(None) if r.plugin is not None]
    if not include_third_party:
        recs = [r for r in recs if r.value.startswith(BUILTIN_PREFIX)]
    return recs


def _first_line(text: str) -> str:
    for para in (text or "").strip().split("\n\n"):
        return " ".join(para.split())
    return ""


def collect(include_third_party: bool = False) -> list[CommandDoc]:
    """The root, every group and every registered command, depth first in path order."""
    import typer.main

    from .cli import build_app

    records = _records(include_third_party)
    by_path = {tuple(r.plugin.parts): r for r in records}
    root = typer.main.get_command(build_app(records=records))
    root_ctx = root.make_context("cardiomesh", [], resilient_parsing=True,
                                 terminal_width=WIDTH, max_content_width=WIDTH)
    out: list[CommandDoc] = []

    def visit(cmd, ctx, path):
        rec = by_path.get(path)
        is_group = hasattr(cmd, "list_commands")
        summary = rec.plugin.summary if rec is not None else _first_line(cmd.help or "")
        doc = CommandDoc(path=path, summary=" ".join(summary.split()), help_text=ctx.get_help(),
                         is_group=is_group, distribution=rec.distribution if rec is not None else "cardiomesh")
        for p in cmd.get_params(ctx):
            if getattr(p, "param_type_name", "") != "option":
                continue
            record = p.get_help_record(ctx)
            if record is None:  # hidden
                continue
            doc.options.append(OptionDoc(names=tuple(p.opts) + tuple(p.secondary_opts), signature=record[0],
                                         help=" ".join((p.help or "").split()),
                                         takes_value=not getattr(p, "is_flag", False)))
        out.append(doc)
        if is_group:
            for name in sorted(cmd.list_commands(ctx)):
                sub = cmd.get_command(ctx, name)
                sub_ctx = sub.make_context(name, [], parent=ctx, resilient_parsing=True)
                visit(sub, sub_ctx, path + (name,))

    visit(root, root_ctx, ())
    return out


def render(include_third_party: bool = False) -> str:
    """The whole Markdown reference, deterministic for a given set of commands."""
    docs = collect(include_third_party)
    lines = [HEADER, "## Contents", ""]
    for d in docs:
        indent = "  " * max(len(d.path) - 1, 0)
        lines.append(f"{indent}- [`{d.title}`](#{d.anchor}): {d.summary}")
    for d in docs:
        lines += ["", f"## {d.title}", ""]
        if d.path and d.distribution != "cardiomesh":
            lines += [f"From the plugin distribution `{d.distribution}`.", ""]
        lines += ["```text", d.help_text.rstrip().replace("\x1b", ""), "```"]
    text = "\n".join(lines) + "\n"
    return "\n".join(line.rstrip() for line in text.split("\n"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cardiomesh_cli.docs", description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help=f"file to write (default: print to stdout; the repository's is {DEFAULT_OUTPUT})")
    parser.add_argument("--all", action="store_true", help="include installed third-party commands")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 when OUTPUT differs from the generated text")
    args = parser.parse_args(argv)
    text = render(include_third_party=args.all)
    if args.check:
        target = args.output or DEFAULT_OUTPUT
        if not target.exists() or target.read_text(encoding="utf-8") != text:
            print(f"{target} is stale: run `make docs`", file=sys.stderr)
            return 1
        return 0
    if args.output is None:
        sys.stdout.write(text)
        return 0
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_name(args.output.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(args.output)
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
