"""cardiomesh plugins: list every command with its distribution and version."""

from __future__ import annotations

import json

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import Json


def list_plugins() -> list[dict]:
    from cardiomesh_cli.registry import discover

    out = []
    for rec in discover(None):
        out.append({
            "command": rec.name.replace(".", " "),
            "entry_point": rec.name,
            "distribution": rec.distribution,
            "version": rec.version,
            "module": rec.value,
            "summary": rec.plugin.summary if rec.plugin else None,
            # the declared contract (cardiomesh_cli/plugin.py)
            "function": rec.plugin.function_name if rec.plugin else None,
            "inputs": {n: list(rec.plugin.requires.get(n, ())) for n in rec.plugin.inputs} if rec.plugin else None,
            "outputs": {n: list(rec.plugin.guarantees.get(n, ())) for n in rec.plugin.outputs} if rec.plugin else None,
            "meta": rec.plugin.meta if rec.plugin else None,
            "status": "ok" if rec.plugin else "failed",
            "error": rec.error,
        })
    return out


def command(json_output: Json = False):
    """List every registered command with the distribution and version that
    provides it, and any plugin that failed to load with the reason."""
    rows = list_plugins()
    if json_output:
        print(json.dumps(rows, indent=2))
        return
    from rich.table import Table

    from cardiomesh_cli.console import out_console

    table = Table(title="cardiomesh plugins")
    for col in ("command", "distribution", "version", "status", "summary / error"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["command"], r["distribution"], r["version"],
                      "[green]ok[/]" if r["status"] == "ok" else "[red]failed[/]",
                      r["summary"] if r["status"] == "ok" else r["error"])
    out_console().print(table)


plugin = Plugin(path="plugins", summary="List installed commands, their distribution and version, and failed plugins.",
                command=command, function=list_plugins, inputs=(), outputs=())
