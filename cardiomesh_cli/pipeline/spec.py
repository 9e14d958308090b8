"""A pipeline file read and checked before anything runs: keys, variables,
commands, options, inputs, references between steps, saved names and tag names."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from .commands import (click_command, find_param, is_argument, is_path_param, long_name, looks_like_file,
                       option_names)

TOP_KEYS = {"name", "description", "vars", "names", "steps"}
STEP_KEYS = {"id", "run", "in", "with", "save", "ext", "description", "when"}
#: values of a step's ``when:`` that skip it (after ${var} substitution, case-insensitive)
FALSE_WORDS = {"", "0", "0.0", "false", "no", "off", "none"}
VAR_RE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_.-]*)\}")
REF_RE = re.compile(r"^@([A-Za-z0-9_][A-Za-z0-9_-]*)(?:\.([A-Za-z_][A-Za-z0-9_]*))?$")
ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_-]*$")
NOT_STEPS = {"run", "plugins"}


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
    #: ids of the steps left out because no later step reads their output and none is saved
    #: (e.g. the sample step of a pipeline given its input with --set input=FILE)
    unused: list = field(default_factory=list)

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


def _as_ref(value) -> Ref | None:
    if isinstance(value, str):
        m = REF_RE.match(value.strip())
        if m:
            return Ref(m.group(1), m.group(2))
    return None


# ------------------------------------------------------------------ packaged pipelines

#: the paper's pipelines, shipped inside the package (``cardiomesh run NAME``)
PACKAGED_DIR = Path(__file__).resolve().parent.parent / "pipelines"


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
    from ..io.formats import all_extensions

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
    from ..io.tagnames import parse_tag_names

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

    from ..registry import command_names, get_plugin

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
        in_args = [p for p in cmd.params if is_argument(p) and p.name not in out_names]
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
                    is_path_param(prm, plugin) or (is_argument(prm) and looks_like_file(v))):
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
            prm = find_param(cmd, str(name))
            if prm is None and str(name).replace("-", "_") in out_names:
                prm = params[str(name).replace("-", "_")]
            if prm is None or prm.name in out_names:
                why = "is an output: the pipeline sets it (use 'save:' to keep a file)" if prm is not None else "unknown option"
                raise _err(spec_path, f"{where}: {why} {str(name)!r}",
                           hint="valid options: " + ", ".join(n for n in option_names(cmd) if find_param(cmd, n).name not in out_names))
            if isinstance(value, dict):
                raise _err(spec_path, f"{where}: option {name!r} must be a value or a list, not a mapping")
            if prm.multiple or (prm.nargs and prm.nargs > 1):
                vals = value if isinstance(value, list) else [value]
                options[prm.name] = [resolve_value(v, prm, f"option {name}") for v in vals]
            else:
                if isinstance(value, list):
                    raise _err(spec_path, f"{where}: option {name!r} takes one value, not a list")
                options[prm.name] = resolve_value(value, prm, f"option {name}")
            shown[long_name(prm)] = value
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
    # a step runs only when a saved output depends on it
    needed = {s.id for s, _, _ in pipe.saved}
    for s in reversed(steps):
        if s.id in needed:
            needed.update(r.step for r in step_refs(s))
    pipe.unused = [s.id for s in steps if s.id not in needed]
    pipe.steps = [s for s in steps if s.id in needed]
    return pipe


def step_refs(step: Step) -> list[Ref]:
    """The references to earlier steps' outputs among a step's inputs and options."""
    values = list(step.args) + [x for v in step.options.values() for x in (v if isinstance(v, list) else [v])]
    return [v for v in values if isinstance(v, Ref)]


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
