"""Command lines for every registered command, built from the registry (so a new
plugin is covered without editing the tests): the inputs get the given files, the
outputs a path in the output folder, required options a plain value of their type."""

from __future__ import annotations

from pathlib import Path


def registered():
    """(plugin, click command) of every registered command, in name order."""
    from cardiomesh_cli.pipeline import click_command
    from cardiomesh_cli.registry import discover

    out = []
    for rec in sorted(discover(None), key=lambda r: r.name):
        if rec.plugin is not None:
            out.append((rec.plugin, click_command(rec.plugin)))
    return out


def _is_argument(p) -> bool:
    return getattr(p, "param_type_name", "") == "argument"


def _flag(p) -> str:
    longs = [o for o in p.opts if o.startswith("--")]
    return longs[0] if longs else p.opts[0]


def bare(p) -> str:
    try:
        return str(p.bare_type()).lower()
    except Exception:
        return ""


#: the least a command needs beyond its required options to get past its own option
#: checks (one of two options, "nothing to do")
MINIMAL = {"refine": {"--array": "f"}, "transform": {"--scale": "2"}}


def argv_for(plugin, cmd, inputs: list[Path], outdir: Path, extra: dict | None = None) -> list[str]:
    """``cardiomesh PATH... ARGS``: every input parameter gets the next file of ``inputs``
    (cycled), outputs go to ``outdir/out.<ext>``, required options get ``1``;
    ``extra`` maps option flags to values (overriding)."""
    extra = {**MINIMAL.get(plugin.path, {}), **(extra or {})}
    argv = list(plugin.parts)
    files = list(inputs)
    k = 0

    def next_input():
        nonlocal k
        f = files[k % len(files)]
        k += 1
        return str(f)

    for p in cmd.params:
        if p.name in plugin.outputs:
            ext = ".png" if plugin.path == "render" else ".html" if plugin.path == "report" else ".vtu" \
                if plugin.path in ("tetmesh", "tethex", "refine", "connect.meshes") else ".vtp"
            if plugin.path == "convert":
                ext = ".vtu"
            target = str(outdir / f"out{ext}")
            argv += [target] if _is_argument(p) else [_flag(p), target]
        elif p.name in plugin.inputs:
            if _is_argument(p):
                argv += [next_input()]
            else:
                argv += [_flag(p), next_input()]
        elif not _is_argument(p) and p.required and _flag(p) not in extra:
            argv += [_flag(p), "1"]
    for flag, value in extra.items():
        if value is True:
            argv.append(flag)
        elif isinstance(value, (list, tuple)):
            argv += [flag, *map(str, value)]
        else:
            argv += [flag, str(value)]
    return argv


def with_inputs(commands):
    return [(p, c) for p, c in commands if p.inputs]
