"""Pipelines: a declarative list of registered commands run in one process.

A pipeline file (YAML)::

    name: lv-muscle
    description: what it builds
    vars:                      # ${key} anywhere below; --set key=value overrides
      data: ${spec_dir}/data
      h: 1.0
    steps:
      - id: wall                         # optional; default: the command's last word
        run: connect boolean             # a command path (spaces or dots)
        in: [${data}/epi.vtp, ${data}/endo.vtp]   # positional inputs
        with: {op: difference, size: ${h}}         # options, by long name
      - id: tets
        run: tetmesh
        in: "@wall"                      # the output of an earlier step (quote it: YAML)
        with: {size: ${h}}
        save: lv_tets.vtu                # written to OUTDIR at the end

Every step runs through the real command (its Typer/click parsing, defaults and
checks); intermediate outputs live in an in-memory folder
(:class:`cardiomesh_cli.pipeline_store.memory_folder`), so nothing is parsed or written twice,
and only the ``save`` outputs are written — atomically, after every step has
succeeded, each with its provenance (the step, its options and the hashes of the
pipeline's input files) in the file and in the ``OUT.json`` sidecar.

The whole spec is checked before anything runs: unknown keys, commands and
options, inputs that do not exist and references to outputs that no earlier step
produces all exit 2 naming the problem and listing the valid choices.

The package: :mod:`.spec` reads and checks a pipeline file, :mod:`.run` runs it,
:mod:`.commands` is what both need to know of a registered command.
"""

from .commands import click_command, option_names
from .run import WORK_PREFIX, check_parse, pipe_timings, plan_rows, print_plan, run_pipeline
from .spec import (MAX_SPEC_BYTES, MAX_SPEC_NODES, MAX_SUBSTITUTED_CHARS, PACKAGED_DIR, Pipeline, Ref, Step, confine,
                   load_pipeline, packaged_pipelines, parse_sets, pipeline_summary, resolve_pipeline)

__all__ = ["click_command", "option_names", "WORK_PREFIX", "check_parse", "pipe_timings", "plan_rows", "print_plan",
           "run_pipeline", "MAX_SPEC_BYTES", "MAX_SPEC_NODES", "MAX_SUBSTITUTED_CHARS", "PACKAGED_DIR", "Pipeline",
           "Ref", "Step", "confine", "load_pipeline", "packaged_pipelines", "parse_sets", "pipeline_summary",
           "resolve_pipeline"]
