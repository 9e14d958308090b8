"""cardiomesh run: a pipeline file of registered commands, in one process."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin


def run_pipeline_file(spec: str | Path, outdir: str | Path = ".", sets: dict | None = None,
                      force: bool = False) -> list[Path]:
    """Check and run the pipeline ``spec`` (a file, or a packaged pipeline's name);
    returns the files written into ``outdir``."""
    from cardiomesh_cli.pipeline import load_pipeline, run_pipeline

    return run_pipeline(load_pipeline(spec, sets or {}), outdir, force=force)  # spec: a file or a packaged name


def command(
    pipeline: Annotated[Optional[str], typer.Argument(help="A packaged pipeline's name (lv-muscle, biventricular, left-heart, two-chambers; see --list) or a pipeline file (YAML): vars, then steps of registered commands with their options.", show_default=False)] = None,
    list_: Annotated[bool, typer.Option("--list", help="List the packaged pipelines (the paper's, Sections 2.4.1 and 3.1-3.3), one line each, and exit.")] = False,
    set_: Annotated[Optional[list[str]], typer.Option("--set", metavar="KEY=VALUE", help="Override a variable of the pipeline's 'vars' section (repeatable), e.g. --set h=1.5 --set data=/path/to/subject.")] = None,
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder the saved outputs (and their .json provenance sidecars) are written to; created if needed.")] = Path("."),
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Check the pipeline and print the plan (steps, inputs, options, files written) without running anything.")] = False,
    json_: Annotated[bool, typer.Option("--json", help="With --dry-run: print the plan as JSON on stdout.")] = False,
    keep_intermediates: Annotated[Optional[Path], typer.Option("--keep-intermediates", metavar="DIR", help="Also write every step's output (named STEP.EXT, with its provenance) into DIR as the pipeline goes, to inspect a pipeline; off by default (intermediates stay in memory).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Allow a saved output to overwrite an input file of the pipeline.")] = False,
):
    """Run a pipeline: a list of cardiomesh commands (built-in or from any
    installed plugin), each with its options, in one process on in-memory meshes.

    The paper's pipelines ship with cardiomesh and run by name on sample
    geometries (cardiomesh run biventricular -o out; --list shows them); --set
    replaces their inputs and parameters (see each one's vars with --dry-run).

    Each step runs through the real command, so its options, defaults and checks
    are exactly the command line's, and each step's output is validated as the
    command does.  Intermediate meshes stay in memory; only the steps marked
    'save:' are written into the output folder, atomically and only once every
    step has succeeded.  Every saved file records the pipeline step, its options,
    its upstream steps and the sha256 of the pipeline's input files.

    The whole file is checked before anything runs: an unknown command or option,
    a missing input file, or a reference (@step) to an output that no earlier
    step produces exits 2 naming it and listing the valid choices.
    Variables: ${key} from the 'vars' section (overridden by --set) and the
    built-ins ${spec_dir} (the pipeline file's folder) and ${cwd}.
    """
    import json

    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.pipeline import (load_pipeline, packaged_pipelines, parse_sets, pipeline_summary, plan_rows,
                                         print_plan, run_pipeline)

    if list_:
        from cardiomesh_cli.console import out_console

        con = out_console()
        for name, path in packaged_pipelines().items():
            con.print(f"{name}: {pipeline_summary(path)}", markup=False, soft_wrap=True)
        return
    if pipeline is None:
        raise InputError("no pipeline given", hint="a packaged name (cardiomesh run --list) or a pipeline file")
    pipe = load_pipeline(pipeline, parse_sets(set_))
    if dry_run:
        from cardiomesh_cli.pipeline import check_parse

        check_parse(pipe)
        if json_:
            print(json.dumps({"pipeline": pipe.name, "output": str(output), "steps": plan_rows(pipe)}, indent=2))
        else:
            print_plan(pipe, output)
        return
    run_pipeline(pipe, output, force=force, keep=keep_intermediates)


plugin = Plugin(path="run", summary="Run a pipeline file: registered commands in one process on in-memory meshes.",
                command=command, function=run_pipeline_file, inputs=("pipeline",), outputs=())
