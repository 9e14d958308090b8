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
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import CardiomeshError, InputError

TOP_KEYS = {"name", "description", "vars", "names", "steps"}
STEP_KEYS = {"id", "run", "in", "with", "save", "ext", "description", "when"}
#: values of a step's ``when:`` that skip it (after ${var} substitution, case-insensitive)
FALSE_WORDS = {"", "0", "0.0", "false", "no", "off", "none"}
VAR_RE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_.-]*)\}")
REF_RE = re.compile(r"^@([A-Za-z0-9_][A-Za-z0-9_-]*)(?:\.([A-Za-z_][A-Za-z0-9_]*))?$")
ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_-]*$")
NOT_STEPS = {"run", "plugins"}


# ------------------------------------------------------------------ click helpers


from .clickcompat import exception_classes as _exc_classes  # noqa: E402


def click_command(plugin):
    """The click command of one plugin, parsed exactly as on the command line."""
    import typer
    import typer.main

    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
    from .registry import command_function
    from .values import harden

    app.command(name=plugin.parts[-1])(command_function(plugin))
    return harden(typer.main.get_command(app))


def _is_argument(prm) -> bool:
    return getattr(prm, "param_type_name", "") == "argument"


def _bare_type(prm):
    try:
        bt = prm.bare_type() if callable(getattr(prm, "bare_type", None)) else None
    except Exception:
        bt = None
    if bt is None:
        bt = getattr(prm, "type", None)
    return bt


def _is_path_param(prm, plugin) -> bool:
    if prm.name in plugin.inputs:
        return True
    bt = _bare_type(prm)
    if bt is Path or (isinstance(bt, type) and issubclass(bt, os.PathLike)):
        return True
    return type(bt).__name__ == "Path"  # plain click.Path


def _looks_like_file(value: str) -> bool:
    """A positional value typed as plain text that names a file (a mesh extension or
    a folder part), e.g. the inputs of a command that declares them as str."""
    from .io.formats import all_extensions

    return os.sep in value or Path(value).suffix.lower() in all_extensions()


def _is_flag(prm) -> bool:
    return bool(getattr(prm, "is_flag", False)) and not getattr(prm, "count", False)


def _long_name(prm) -> str:
    longs = [o for o in prm.opts if o.startswith("--")]
    return (longs[0] if longs else prm.opts[0]).lstrip("-")


def option_names(cmd) -> list[str]:
    """The options a step may set: long names of the command's options (not the outputs)."""
    return sorted(_long_name(p) for p in cmd.params if not _is_argument(p) and p.name != "help")


# ------------------------------------------------------------------ spec model


@dataclass
class Ref:
    step: str
    output: str | None = None

    def __str__(self) -> str:
        return f"@{self.step}" + (f".{self.output}" if self.output else "")


@dataclass
class Step:
    index: int
    id: str
    run: str
    plugin: Any
    cmd: Any
    args: list  # positional inputs: str | Ref
    options: dict  # click param name -> value (str | Ref | list | bool)
    shown_options: dict  # option long name -> value as written (for the plan and provenance)
    save: dict  # output param name -> file name in OUTDIR
    ext: str
    outputs: list  # output param names that get a work path
    files: list = field(default_factory=list)  # input files on disk this step reads


@dataclass
class Pipeline:
    name: str
    description: str
    path: Path
    vars: dict
    steps: list
    #: tag names for every step (``names:``), as ``--tag-names`` gives them to one command
    names: dict = field(default_factory=dict)

    @property
    def saved(self) -> list[tuple[Step, str, str]]:
        return [(s, out, name) for s in self.steps for out, name in s.save.items()]

    def input_files(self) -> list[Path]:
        seen, out = set(), []
        for s in self.steps:
            for f in s.files:
                if f not in seen:
                    seen.add(f)
                    out.append(f)
        return out


def _err(spec_path, msg, hint=None):
    return InputError(msg, spec_path, hint=hint)


def substitute(value, variables: dict, spec_path, where: str):
    """Replace ``${key}`` in strings (recursively in lists and mappings)."""
    if isinstance(value, str):
        m = VAR_RE.fullmatch(value)
        if m and m.group(1) in variables and not isinstance(variables[m.group(1)], str):
            return variables[m.group(1)]  # keep numbers and booleans as such

        def rep(mt):
            key = mt.group(1)
            if key not in variables:
                raise _err(spec_path, f"{where}: unknown variable ${{{key}}}",
                           hint="defined: " + (", ".join(sorted(variables)) or "none") + "; set one with --set KEY=VALUE")
            v = variables[key]
            return "true" if v is True else "false" if v is False else str(v)
        out = VAR_RE.sub(rep, value)
        if len(out) > MAX_SUBSTITUTED_CHARS:
            raise _err(spec_path, f"{where}: ${{...}} substitution builds a string of {len(out)} characters; "
                       f"refused (at most {MAX_SUBSTITUTED_CHARS})")
        return out
    if isinstance(value, list):
        return [substitute(v, variables, spec_path, where) for v in value]
    if isinstance(value, dict):
        return {k: substitute(v, variables, spec_path, where) for k, v in value.items()}
    return value


def _resolve_vars(raw: dict, overrides: dict, spec_path: Path) -> dict:
    import yaml

    builtins = {"spec_dir": str(spec_path.resolve().parent), "cwd": os.getcwd()}
    merged = dict(raw)
    for k, v in overrides.items():
        try:
            merged[k] = yaml.safe_load(v) if v.strip() else ""
        except yaml.YAMLError:
            merged[k] = v
        if isinstance(merged[k], (dict, list)) or merged[k] is None:
            merged[k] = v
    unknown = sorted(set(overrides) - set(raw))
    if unknown:
        raise _err(spec_path, f"--set {unknown[0]}: the pipeline has no variable {unknown[0]!r}",
                   hint="variables: " + (", ".join(sorted(raw)) or "none"))
    out = dict(builtins)
    pending = dict(merged)
    # variables may use each other (and the built-ins); resolve in dependency order
    for _ in range(len(pending) + 1):
        progressed = False
        for k in list(pending):
            v = pending[k]
            deps = set(VAR_RE.findall(v)) if isinstance(v, str) else set()
            if deps - set(out):
                continue
            out[k] = substitute(v, out, spec_path, f"vars.{k}")
            del pending[k]
            progressed = True
        if not pending or not progressed:
            break
    if pending:
        k = sorted(pending)[0]
        missing = sorted(set(VAR_RE.findall(str(pending[k]))) - set(out) - set(pending))
        what = f"unknown variable ${{{missing[0]}}}" if missing else "variables refer to each other in a cycle"
        raise _err(spec_path, f"vars.{k}: {what}", hint="defined: " + ", ".join(sorted(set(out) | set(pending))))
    return out


def _find_param(cmd, key: str):
    want = key.lstrip("-")
    for p in cmd.params:
        if _is_argument(p):
            continue
        names = {o.lstrip("-") for o in list(p.opts) + list(p.secondary_opts)}
        if want in names or want.replace("_", "-") in names or p.name == want.replace("-", "_"):
            return p
    return None


def _as_ref(value) -> Ref | None:
    if isinstance(value, str):
        m = REF_RE.match(value.strip())
        if m:
            return Ref(m.group(1), m.group(2))
    return None


# ------------------------------------------------------------------ packaged pipelines

#: the paper's pipelines, shipped inside the package (``cardiomesh run NAME``)
PACKAGED_DIR = Path(__file__).resolve().parent / "pipelines"


def packaged_pipelines() -> dict[str, Path]:
    """Name -> file of every pipeline shipped with cardiomesh, sorted by name."""
    return {p.stem: p for p in sorted(PACKAGED_DIR.glob("*.yaml"))}


def pipeline_summary(path: str | Path) -> str:
    """The ``description`` line of a pipeline file ('' when it has none)."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return ""
    return str(data.get("description", "")) if isinstance(data, dict) else ""


def resolve_pipeline(spec: str | Path) -> Path:
    """A pipeline file: ``spec`` itself when it is a file, else the packaged
    pipeline of that name; InputError (listing the names) otherwise."""
    path = Path(spec)
    if path.is_file():
        return path
    packaged = packaged_pipelines()
    if str(spec) in packaged:
        return packaged[str(spec)]
    hint = "packaged pipelines: " + ", ".join(packaged) + " (cardiomesh run --list), or a pipeline file"
    raise InputError("no such pipeline file or packaged pipeline", path, hint=hint)


#: limits of a pipeline file: its size, and the number of YAML nodes once every alias
#: is expanded (a "billion laughs" file of 10 aliases × 8 levels expands to 10^8 nodes)
MAX_SPEC_BYTES = 1 << 20
MAX_SPEC_NODES = 100_000
#: the longest string a ${var} substitution may build (vars that repeat each other)
MAX_SUBSTITUTED_CHARS = 65_536


def _read_yaml(spec_path: Path):
    """The pipeline file as plain Python data, refusing what is not a YAML pipeline: a
    file that is not UTF-8 text, larger than :data:`MAX_SPEC_BYTES`, or whose aliases
    would expand to more than :data:`MAX_SPEC_NODES` nodes (checked on the composed node
    graph, where an alias is one shared node, before anything is expanded)."""
    import yaml

    size = spec_path.stat().st_size
    if size > MAX_SPEC_BYTES:
        raise _err(spec_path, f"not a YAML pipeline ({size} bytes; a pipeline file is at most {MAX_SPEC_BYTES} bytes)")
    blob = spec_path.read_bytes()
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError:
        raise _err(spec_path, "not a YAML pipeline (not UTF-8 text)") from None
    if "\x00" in text:
        raise _err(spec_path, "not a YAML pipeline (binary data)")
    loader = yaml.SafeLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except RecursionError:
            raise _err(spec_path, "not a YAML pipeline (nested too deeply)") from None
        if node is None:
            return None
        expanded: dict[int, int] = {}

        def count(n) -> int:  # expanded size, each shared node counted once per use
            key = id(n)
            if key in expanded:
                return expanded[key]
            expanded[key] = 1  # a recursive alias counts once (the constructor handles it)
            total = 1
            if isinstance(n, yaml.SequenceNode):
                total += sum(count(c) for c in n.value)
            elif isinstance(n, yaml.MappingNode):
                total += sum(count(k) + count(v) for k, v in n.value)
            expanded[key] = min(total, MAX_SPEC_NODES + 1)
            return expanded[key]

        n_nodes = count(node)
        if n_nodes > MAX_SPEC_NODES:
            raise _err(spec_path, f"YAML aliases expand to more than {MAX_SPEC_NODES} values; refused "
                       "(a pipeline is a short list of steps)")
        try:
            return loader.construct_document(node)
        except RecursionError:
            raise _err(spec_path, "not a YAML pipeline (nested too deeply)") from None
    finally:
        loader.dispose()


def check_save_name(name, spec_path, where: str) -> None:
    """A ``save:`` name is a relative path inside the output folder (no '..', not absolute)."""
    p = Path(str(name))
    if not str(name).strip() or p.is_absolute() or ".." in p.parts or str(name).startswith("~"):
        raise _err(spec_path, f"{where}: save name {name!r} must be relative to the output folder")


#: outputs that are not meshes (render's picture, report's page)
OTHER_OUTPUT_FORMATS = {".png", ".html"}


def check_ext(ext, spec_path, where: str) -> str:
    """A step's ``ext:`` is a plain extension from the format list ('.vtu', 'vtp', ...)."""
    from .io.formats import all_extensions

    text = str(ext).strip()
    norm = text if text.startswith(".") else "." + text
    valid = all_extensions() | OTHER_OUTPUT_FORMATS
    if not re.fullmatch(r"\.[A-Za-z0-9]+", norm) or norm.lower() not in valid:
        raise _err(spec_path, f"{where}: ext {text!r} is not an output extension",
                   hint="valid: " + " ".join(sorted(valid)))
    return norm.lower()


def confine(outdir: Path, name: str) -> Path:
    """``outdir / name``, refused (exit 2) when it resolves outside ``outdir`` (a symlinked
    folder or file inside the output folder that points elsewhere)."""
    root = Path(outdir).resolve()
    target = (Path(outdir) / name)
    real = target.resolve()
    if real != root and root not in real.parents:
        raise InputError(f"resolves to {real}, outside the output folder {root}; not written", target,
                         hint="remove the symbolic link or choose another save name")
    return target


def _parse_names(raw, spec_path) -> dict[int, str]:
    """The ``names:`` entry: a mapping ``{5: BASE, 6: ENDO}`` or the ``--tag-names``
    text ``"5=BASE,6=ENDO"``; the same checks as ``--tag-names``."""
    from .io.tagnames import parse_tag_names

    if raw is None:
        return {}
    if isinstance(raw, dict):
        text = ",".join(f"{k}={v}" for k, v in raw.items())
    elif isinstance(raw, str):
        text = raw
    else:
        raise _err(spec_path, "'names' must map tags to names, e.g. names: {5: BASE, 6: ENDO}")
    try:
        return parse_tag_names(text)
    except InputError as exc:
        raise _err(spec_path, f"names: {exc.message}", hint=exc.hint) from None


def load_pipeline(path: str | Path, overrides: dict | None = None) -> Pipeline:
    """Parse and check a pipeline file; raise InputError (exit 2) naming any problem."""
    import yaml

    from .registry import command_names, get_plugin

    spec_path = resolve_pipeline(path)
    try:
        data = _read_yaml(spec_path)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        hint = "quote references to earlier steps: in: \"@step\"" if "'@'" in str(exc) else None
        raise _err(spec_path, f"not valid YAML ({where}{problem})", hint=hint) from None
    if not isinstance(data, dict):
        raise _err(spec_path, "not a YAML pipeline (a pipeline is a mapping with a 'steps' list)")
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise _err(spec_path, f"unknown key {unknown[0]!r}", hint="valid: " + ", ".join(sorted(TOP_KEYS)))
    raw_vars = data.get("vars") or {}
    if not isinstance(raw_vars, dict):
        raise _err(spec_path, "'vars' must be a mapping of names to values")
    variables = _resolve_vars({str(k): v for k, v in raw_vars.items()}, overrides or {}, spec_path)
    raw_steps = data.get("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise _err(spec_path, "the pipeline has no steps (a 'steps' list is needed)")
    valid_cmds = [c for c in command_names() if c not in NOT_STEPS]
    steps: list[Step] = []
    produced: dict[str, Step] = {}
    for i, raw in enumerate(raw_steps, 1):
        where = f"step {i}"
        if not isinstance(raw, dict):
            raise _err(spec_path, f"{where}: a step is a mapping with at least 'run'")
        bad = sorted(set(raw) - STEP_KEYS)
        if bad:
            raise _err(spec_path, f"{where}: unknown key {bad[0]!r}", hint="valid: " + ", ".join(sorted(STEP_KEYS)))
        run = raw.get("run")
        if not isinstance(run, str) or not run.strip():
            raise _err(spec_path, f"{where}: 'run' must name a command", hint="valid: " + ", ".join(c.replace(".", " ") for c in valid_cmds))
        key = ".".join(run.replace(".", " ").split())
        if key not in valid_cmds:
            raise _err(spec_path, f"{where}: unknown command {run!r}",
                       hint="valid: " + ", ".join(c.replace(".", " ") for c in valid_cmds))
        plugin = get_plugin(key)
        sid = str(raw.get("id") or plugin.parts[-1])
        if sid in produced:
            if raw.get("id"):
                raise _err(spec_path, f"{where}: step id {sid!r} is used twice")
            n = 2
            while f"{sid}{n}" in produced:
                n += 1
            sid = f"{sid}{n}"
        if not ID_RE.match(sid):
            raise _err(spec_path, f"{where}: step id {sid!r} may use letters, digits, '_' and '-' only")
        where = f"step {i} ({sid}: {run})"
        if "when" in raw:
            # a conditional step: skipped, its id stands for its first input (an earlier step)
            cond = substitute(raw["when"], variables, spec_path, where)
            if isinstance(cond, (dict, list)):
                raise _err(spec_path, f"{where}: 'when' must be a value, e.g. when: \"${{staircase}}\"")
            if str(cond).strip().lower() in FALSE_WORDS:
                first = substitute(raw.get("in", []), variables, spec_path, where)
                first = first[0] if isinstance(first, list) and first else first
                ref = _as_ref(first) if isinstance(first, str) else None
                if ref is None or ref.step not in produced or not raw.get("id"):
                    raise _err(spec_path, f"{where}: a step with 'when' needs an 'id' and an earlier step's "
                               "output as its first input (it stands for that output when skipped)")
                if raw.get("save"):
                    raise _err(spec_path, f"{where}: a step with 'when' cannot 'save' (it may not run)")
                produced[sid] = produced[ref.step]
                continue
        cmd = click_command(plugin)
        params = {p.name: p for p in cmd.params}
        out_names = [n for n in plugin.outputs if n in params]
        if not out_names:
            raise _err(spec_path, f"{where}: the command writes no output file, so it cannot be a pipeline step")
        # positional inputs
        ins = substitute(raw.get("in", []), variables, spec_path, where)
        if ins is None:
            ins = []
        if not isinstance(ins, list):
            ins = [ins]
        ins = [str(v) if not isinstance(v, str) else v for v in ins]
        in_args = [p for p in cmd.params if _is_argument(p) and p.name not in out_names]
        max_in = sum(1 if p.nargs == 1 else 10**6 for p in in_args if p.nargs != 0)
        need = sum(1 for p in in_args if p.required)
        if len(ins) > max_in or len(ins) < need:
            names = " ".join(p.name.upper() for p in in_args) or "none"
            raise _err(spec_path, f"{where}: {len(ins)} input(s) given, the command takes {names}")
        args: list = []
        files: list[Path] = []

        def resolve_value(v, prm, label):
            ref = _as_ref(v) if isinstance(v, str) else None
            if ref is not None:
                src = produced.get(ref.step)
                if src is None:
                    later = any(str(r.get("id") or "") == ref.step for r in raw_steps[i:] if isinstance(r, dict))
                    raise _err(spec_path, f"{where}: {label} {ref} refers to "
                               + ("a later step" if later else "no earlier step"),
                               hint="earlier steps: " + (", ".join(produced) or "none"))
                out = ref.output or src.outputs[0]
                if out not in src.plugin.outputs or out not in {p.name for p in src.cmd.params}:
                    raise _err(spec_path, f"{where}: {label} {ref}: step {ref.step!r} has no output {out!r}",
                               hint="outputs: " + ", ".join(n for n in src.plugin.outputs if n in {p.name for p in src.cmd.params}))
                if out not in src.outputs:
                    src.outputs.append(out)
                return Ref(src.id, out if out != src.outputs[0] else None)
            if prm is not None and isinstance(v, str) and v and (
                    _is_path_param(prm, plugin) or (_is_argument(prm) and _looks_like_file(v))):
                p = Path(v)
                if not p.exists():
                    raise _err(spec_path, f"{where}: {label} file not found: {v}")
                if p.resolve() not in files:
                    files.append(p.resolve())
            return v

        pos = list(ins)
        for prm in in_args:
            if not pos:
                break
            if prm.nargs == 1:
                args.append(resolve_value(pos.pop(0), prm, f"input {prm.name.upper()}"))
            else:
                args.extend(resolve_value(v, prm, f"input {prm.name.upper()}") for v in pos)
                pos = []
        # options
        opts_raw = raw.get("with") or {}
        if not isinstance(opts_raw, dict):
            raise _err(spec_path, f"{where}: 'with' must be a mapping of option names to values")
        opts_raw = substitute(opts_raw, variables, spec_path, where)
        options, shown = {}, {}
        for name, value in opts_raw.items():
            prm = _find_param(cmd, str(name))
            if prm is None and str(name).replace("-", "_") in out_names:
                prm = params[str(name).replace("-", "_")]
            if prm is None or prm.name in out_names:
                why = "is an output: the pipeline sets it (use 'save:' to keep a file)" if prm is not None else "unknown option"
                raise _err(spec_path, f"{where}: {why} {str(name)!r}",
                           hint="valid options: " + ", ".join(n for n in option_names(cmd) if _find_param(cmd, n).name not in out_names))
            if isinstance(value, dict):
                raise _err(spec_path, f"{where}: option {name!r} must be a value or a list, not a mapping")
            if prm.multiple or (prm.nargs and prm.nargs > 1):
                vals = value if isinstance(value, list) else [value]
                options[prm.name] = [resolve_value(v, prm, f"option {name}") for v in vals]
            else:
                if isinstance(value, list):
                    raise _err(spec_path, f"{where}: option {name!r} takes one value, not a list")
                options[prm.name] = resolve_value(value, prm, f"option {name}")
            shown[_long_name(prm)] = value
        # outputs kept in OUTDIR
        save_raw = raw.get("save")
        save: dict[str, str] = {}
        if isinstance(save_raw, str):
            save[out_names[0]] = save_raw
        elif isinstance(save_raw, dict):
            for k, v in save_raw.items():
                pn = str(k).replace("-", "_")
                if pn not in out_names:
                    raise _err(spec_path, f"{where}: save: no output {k!r}", hint="outputs: " + ", ".join(out_names))
                save[pn] = str(v)
        elif save_raw is not None:
            raise _err(spec_path, f"{where}: 'save' must be a file name (or a mapping output: name)")
        save = {k: substitute(v, variables, spec_path, where) for k, v in save.items()}
        for v in save.values():
            check_save_name(v, spec_path, where)
        ext = check_ext(raw.get("ext") or (Path(save[out_names[0]]).suffix if out_names[0] in save else "") or ".vtu",
                        spec_path, where)
        outputs = [out_names[0]] + [n for n in save if n != out_names[0]]
        step = Step(i, sid, " ".join(plugin.parts), plugin, cmd, args, options, shown, save, ext, outputs, files)
        steps.append(step)
        produced[sid] = step
    names = [n for s in steps for n in s.save.values()]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _err(spec_path, f"two steps save to the same file {dup[0]!r}")
    name = str(data.get("name") or spec_path.stem)
    pipe = Pipeline(name, str(data.get("description") or ""), spec_path, variables, steps,
                    _parse_names(data.get("names"), spec_path))
    if not pipe.saved:
        last = steps[-1]
        last.save[last.outputs[0]] = f"{last.id}{last.ext}"
    return pipe


# ------------------------------------------------------------------ running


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
        if _is_argument(prm):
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
        if _is_flag(prm):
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


def _check_parse(pipe: Pipeline) -> None:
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
                    _is_argument(prm) and any(isinstance(a, Ref) for a in s.args))):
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

    from .console import out_console

    t = Table(title=f"pipeline {pipe.name}: {len(pipe.steps)} steps → {outdir}", title_justify="left")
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
                "options": {k: shown(s.options[_find_param(s.cmd, k).name]) for k in s.shown_options}}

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
    from . import console, provenance
    from .io import atomic_write, write_mesh
    from .pipeline_store import memory_folder
    from .io.tagnames import get as tag_names
    from .options import write_sidecar, write_with_sidecar

    outdir = Path(outdir)
    for folder in (outdir, Path(keep) if keep else None):
        if folder is not None and folder.exists() and not folder.is_dir():
            raise InputError("is a file, not a folder", folder, hint="give a folder for the outputs")
    _check_parse(pipe)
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
    from .io import tagnames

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
            for s in pipe.steps:
                label = f"step {s.index}/{total} {s.id} ({s.run})"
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


def parse_sets(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise InputError(f"--set {item!r} is not KEY=VALUE", hint="e.g. --set h=1.5")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise InputError(f"--set {item!r} has no key")
        out[k] = v
    return out
