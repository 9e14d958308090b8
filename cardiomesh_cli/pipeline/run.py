"""Running a checked pipeline: every step through its real command in one process,
intermediate meshes in memory, the saved outputs written atomically at the end with
their provenance, and the plan and per-step records."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from ..clickcompat import exception_classes as _exc_classes
from ..errors import CardiomeshError, InputError
from .commands import find_param, is_argument, is_flag, option_names
from .spec import Pipeline, Ref, Step, confine


def _work_path(work: Path, step: Step, out: str) -> Path:
    ext = Path(step.save[out]).suffix if out in step.save else step.ext
    suffix = "" if out == step.outputs[0] else f".{out}"
    return work / f"{step.id}{suffix}{ext}"


def _paths(pipe: Pipeline, work: Path) -> dict:
    paths = {(s.id, o): _work_path(work, s, o) for s in pipe.steps for o in s.outputs}
    paths.update({(s.id, None): paths[(s.id, s.outputs[0])] for s in pipe.steps})
    return paths


def _argv(step: Step, work: Path, paths: dict) -> list[str]:
    """The command line of one step, outputs in the in-memory work folder."""
    def val(v):
        if isinstance(v, Ref):
            return str(paths[(v.step, v.output)])
        if v is True:
            return "true"
        if v is False:
            return "false"
        return str(v)

    argv: list[str] = []
    pos = list(step.args)
    for prm in step.cmd.params:
        if is_argument(prm):
            if prm.name in step.outputs:
                argv.append(str(_work_path(work, step, prm.name)))
            elif prm.nargs == 1:
                if pos:
                    argv.append(val(pos.pop(0)))
            else:
                argv.extend(val(v) for v in pos)
                pos = []
            continue
        flag = prm.opts[0] if not [o for o in prm.opts if o.startswith("--")] else [o for o in prm.opts if o.startswith("--")][0]
        if prm.name in step.outputs:
            argv += [flag, str(_work_path(work, step, prm.name))]
            continue
        if prm.name not in step.options:
            continue
        v = step.options[prm.name]
        if is_flag(prm):
            on = v if isinstance(v, bool) else str(v).strip().lower() in ("1", "true", "yes", "on")
            if on:
                argv.append(flag)
            elif prm.secondary_opts:
                argv.append(prm.secondary_opts[0])
            continue
        if prm.multiple:
            for item in v:
                if prm.nargs and prm.nargs > 1:
                    argv += [flag, *map(val, item if isinstance(item, list) else [item])]
                else:
                    argv += [flag, val(item)]
        elif prm.nargs and prm.nargs > 1:
            argv += [flag, *map(val, v)]
        else:
            argv += [flag, val(v)]
    return argv


def check_parse(pipe: Pipeline) -> None:
    """Parse every step's command line without running it (types, choices, required options)."""
    work = Path(tempfile.gettempdir()) / "cardiomesh-check"
    paths = _paths(pipe, work)
    usage = _exc_classes("ClickException")
    ref_params = set()
    for s in pipe.steps:
        ref_params = {n for n, v in s.options.items() if isinstance(v, Ref) or (isinstance(v, list) and any(isinstance(x, Ref) for x in v))}
        argv = _argv(s, work, paths)
        try:
            ctx = s.cmd.make_context(s.plugin.parts[-1], list(argv), resilient_parsing=False)
            ctx.close()
        except usage as exc:
            prm = getattr(exc, "param", None)
            if prm is not None and (prm.name in ref_params or prm.name in s.outputs or (
                    is_argument(prm) and any(isinstance(a, Ref) for a in s.args))):
                continue  # an in-memory file that does not exist yet
            msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
            raise InputError(f"step {s.index} ({s.id}: {s.run}): {' '.join(msg.split())}", pipe.path,
                             hint="valid options: " + ", ".join(option_names(s.cmd))) from None


def plan_rows(pipe: Pipeline) -> list[dict]:
    rows = []
    for s in pipe.steps:
        rows.append({
            "step": s.index, "id": s.id, "command": s.run,
            "inputs": [str(a) for a in s.args],
            "options": {k: (str(v) if not isinstance(v, list) else [str(x) for x in v]) for k, v in s.shown_options.items()},
            "save": dict(s.save),
        })
    return rows


def print_plan(pipe: Pipeline, outdir: Path) -> None:
    from rich.table import Table

    from ..console import out_console

    unused = f" (not run, no saved output needs them: {', '.join(pipe.unused)})" if pipe.unused else ""
    t = Table(title=f"pipeline {pipe.name}: {len(pipe.steps)} steps → {outdir}{unused}", title_justify="left")
    for col in ("#", "id", "command", "inputs", "options", "writes"):
        t.add_column(col, overflow="fold")
    for r in plan_rows(pipe):
        opts = " ".join(f"--{k} {' '.join(v) if isinstance(v, list) else v}" for k, v in r["options"].items())
        ins = " ".join(os.path.relpath(a) if not a.startswith("@") and os.path.isabs(a) else a for a in r["inputs"])
        t.add_row(str(r["step"]), r["id"], r["command"], ins, opts, " ".join(r["save"].values()) or "(memory)")
    out_console().print(t)


def _step_record(pipe: Pipeline, step: Step, hashes: dict) -> dict:
    """What a step's output carries: the pipeline, the step, its options, the input hashes
    of the whole chain that led to it.  No paths of the machine, no timestamps."""
    by_id = {s.id: s for s in pipe.steps}
    chain, todo = [], [step]
    seen = set()
    while todo:
        s = todo.pop()
        if s.id in seen:
            continue
        seen.add(s.id)
        chain.append(s)
        for v in list(s.args) + [x for v in s.options.values() for x in (v if isinstance(v, list) else [v])]:
            if isinstance(v, Ref):
                todo.append(by_id[v.step])
    chain.sort(key=lambda s: s.index)

    def shown(v):
        if isinstance(v, Ref):
            return str(v)
        if isinstance(v, list):
            return [shown(x) for x in v]
        if isinstance(v, str) and v and Path(v).exists() and Path(v).resolve() in hashes:
            return Path(v).name
        return v

    def desc(s):
        return {"id": s.id, "command": s.run, "inputs": [shown(a) for a in s.args],
                "options": {k: shown(s.options[find_param(s.cmd, k).name]) for k in s.shown_options}}

    files = sorted({f for s in chain for f in s.files}, key=lambda p: (p.name, str(p)))
    return {
        "pipeline": pipe.name,
        **desc(step),
        "upstream": [desc(s) for s in chain if s is not step],
        "pipeline_inputs": [{"path": f.name, "sha256": hashes[f]} for f in files],
    }


WORK_PREFIX = ".cardiomesh-run-"


def _remove_stale_work_folders(outdir: Path) -> None:
    """Work folders left by a killed run (its process is gone) are removed; those of a
    run still going on in the same output folder are left alone."""
    for d in outdir.glob(WORK_PREFIX + "*"):
        try:
            pid = int(d.name[len(WORK_PREFIX):].split("-", 1)[0])
        except ValueError:
            continue
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            continue  # alive
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:
            continue


def run_pipeline(pipe: Pipeline, outdir: str | Path, *, force: bool = False,
                 keep: str | Path | None = None) -> list[Path]:
    """Run every step in one process, then write the saved outputs into ``outdir``
    (and, with ``keep``, every step's output into that folder as it is made)."""
    from .. import console, provenance
    from ..io import atomic_write, write_mesh
    from ..pipeline_store import memory_folder
    from ..io.tagnames import get as tag_names
    from ..options import write_sidecar, write_with_sidecar

    outdir = Path(outdir)
    for folder in (outdir, Path(keep) if keep else None):
        if folder is not None and folder.exists() and not folder.is_dir():
            raise InputError("is a file, not a folder", folder, hint="give a folder for the outputs")
    check_parse(pipe)
    if pipe.unused:
        console.info(f"not run, no saved output needs them: {', '.join(pipe.unused)}")
    inputs = pipe.input_files()
    for _, _, name in pipe.saved:
        target = confine(outdir, name).resolve()
        if target in inputs and not force:
            raise InputError("a saved output would overwrite a pipeline input", outdir / name,
                             hint="choose another name or pass --force")
    hashes = {f: provenance.file_sha256(f) for f in inputs}
    usage = _exc_classes("ClickException")
    exits = _exc_classes("Exit")
    outdir.mkdir(parents=True, exist_ok=True)
    _remove_stale_work_folders(outdir)
    work = Path(tempfile.mkdtemp(prefix=f"{WORK_PREFIX}{os.getpid()}-", dir=outdir))
    by_id = {st.id: st for st in pipe.steps}
    written: list[Path] = []
    timings = []
    # messages of the steps name their in-memory files as @NAME, not by the work folder
    prefixes = (str(work) + os.sep, os.path.relpath(work) + os.sep)
    orig = {k: getattr(console, k) for k in ("info", "warn")}

    def shorten(fn):
        def wrapped(message: str, *a, **kw):
            for pre in prefixes:
                message = str(message).replace(pre, "@")
            return fn(message, *a, **kw)
        return wrapped
    for k, fn in orig.items():
        setattr(console, k, shorten(fn))
    from ..io import tagnames

    option_names = tagnames.option_names()
    tagnames.reset({**pipe.names, **option_names})  # the command line's --tag-names win over the file's
    try:
        with memory_folder(work) as mem:
            paths = _paths(pipe, work)
            total = len(pipe.steps)
            kept = {(st.id, out) for st, out, _ in pipe.saved}
            last_use = {(st.id, o): st.index for st in pipe.steps for o in st.outputs}
            for st in pipe.steps:
                for v in list(st.args) + [x for v in st.options.values() for x in (v if isinstance(v, list) else [v])]:
                    if isinstance(v, Ref):
                        key = (v.step, v.output or by_id[v.step].outputs[0])
                        last_use[key] = max(last_use[key], st.index)
            for k, s in enumerate(pipe.steps, 1):  # k counts the steps that run (s.index: its place in the file)
                label = f"step {k}/{total} {s.id} ({s.run})"
                argv = _argv(s, work, paths)
                provenance.set_step(_step_record(pipe, s, hashes))
                t0 = time.perf_counter()
                try:
                    with console.step(label):
                        s.cmd.main(args=argv, prog_name=f"cardiomesh {s.run}", standalone_mode=False)
                except exits as exc:
                    if int(getattr(exc, "exit_code", 0) or 0) != 0:
                        raise InputError(f"step {s.index} ({s.id}: {s.run}) exited with code {exc.exit_code}") from None
                except usage as exc:
                    msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
                    raise InputError(f"step {s.index} ({s.id}: {s.run}): {' '.join(msg.split())}") from None
                except CardiomeshError as exc:
                    text = exc.one_line()
                    for pre in prefixes:
                        text = text.replace(pre, "@")
                    raise type(exc)(f"step {s.index} ({s.id}: {s.run}): {text}") from None
                finally:
                    provenance.set_step(None)
                timings.append((s, time.perf_counter() - t0))
                for o in s.outputs:
                    p = paths[(s.id, o)]
                    if mem.entry(p) is None and not p.exists():
                        raise InputError(f"step {s.index} ({s.id}: {s.run}) wrote no output {o!r}")
                if keep:  # debugging: every step's output, as the command would have written it
                    for o in s.outputs:
                        src = paths[(s.id, o)]
                        entry = mem.entry(src)
                        dst = confine(Path(keep), src.name)
                        dst.parent.mkdir(parents=True, exist_ok=True)
                        if entry is not None:
                            files = write_mesh(entry.mesh, dst, provenance=entry.provenance, **entry.write_kwargs)
                            write_sidecar(dst, entry.provenance, files, tag_names(entry.mesh))
                        elif src.exists():
                            atomic_write(dst, lambda tmp, src=src: shutil.copyfile(src, tmp))
                # intermediates no later step reads and no one keeps: free them now
                for key, last in last_use.items():
                    if last == s.index and key not in kept:
                        mem.drop(paths[key])
            # every step succeeded: write what is kept
            for s, out, name in pipe.saved:
                src = paths[(s.id, out)]
                target = confine(outdir, name)  # again: a link may have appeared while the steps ran
                target.parent.mkdir(parents=True, exist_ok=True)
                confine(outdir, name)
                entry = mem.entry(src)
                if entry is not None:
                    files = write_with_sidecar(target, lambda: write_mesh(entry.mesh, target, provenance=entry.provenance,
                                                                          **entry.write_kwargs), entry.provenance,
                                               tag_names(entry.mesh))
                else:  # written by the plugin's own writer: copy it in, with its sidecar renamed to it
                    side = src.with_name(src.name + ".json")
                    rec = None
                    if side.exists():
                        import json

                        rec = json.loads(side.read_text()).get("provenance")
                    files = write_with_sidecar(
                        target, lambda src=src, target=target: [atomic_write(target, lambda tmp: shutil.copyfile(src, tmp))
                                                                or target], rec)
                written.extend(files)
                console.info(f"wrote {', '.join(str(f) for f in files)}")
    finally:
        for k, fn in orig.items():
            setattr(console, k, fn)
        tagnames.reset(option_names)
        shutil.rmtree(work, ignore_errors=True)
    pipe_timings[pipe.name] = [(s.id, s.run, dt) for s, dt in timings]
    return written


#: per-step wall times of the last run of each pipeline (for benchmarks)
pipe_timings: dict[str, list[tuple[str, str, float]]] = {}
