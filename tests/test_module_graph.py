"""The import graph of the package and its built-in plugins, read from the source
(module-level and function-level imports alike): no cycles, no plugin imports
another plugin, the core never imports a plugin, and the layers point one way
(kernels import no algorithm; the core modules the algorithms build on import no
algorithm)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"cardiomesh_cli": ROOT / "cardiomesh_cli", "cardiomesh_plugins": ROOT / "plugins"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, base in PACKAGES.items():
        for p in base.rglob("*.py"):
            parts = [pkg, *p.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                # `from pkg import sub` imports the module pkg.sub when it is one
                subs = [f"{src}.{a.name}" for a in node.names if f"{src}.{a.name}" in mods]
                targets = subs if len(subs) == len(node.names) else [src, *subs]
            for t in targets:
                while t and t not in mods and "." in t:  # `import a.b.c` of a name inside a.b
                    t = t.rsplit(".", 1)[0]
                if t in mods and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_the_packages():
    g = _graph()
    assert "cardiomesh_cli.algorithms.tet_hex.template" in g and "cardiomesh_plugins.tag" in g
    # a function-level import is an edge too
    assert "cardiomesh_cli.algorithms.tet_hex.template" in g["cardiomesh_cli.algorithms.tet_hex"]
    assert "cardiomesh_cli.kernels.topology" in g["cardiomesh_cli.validate"]


def test_no_import_cycles():
    cycles = _cycles(_graph())
    assert cycles == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _plugin_of(module: str) -> str:
    """The plugin a module belongs to: ``cardiomesh_plugins.X`` (a module, or a package
    whose modules share its helpers, as ``tag`` does)."""
    return ".".join(module.split(".")[:2])


def test_no_plugin_imports_another_plugin():
    g = _graph()
    bad = [(m, t) for m, ts in g.items() if m.startswith("cardiomesh_plugins.")
           for t in ts if t.startswith("cardiomesh_plugins") and _plugin_of(t) != _plugin_of(m)]
    assert bad == []
    # the check sees the modules of a plugin package (and lets them share)
    assert "cardiomesh_plugins.tag.common" in g["cardiomesh_plugins.tag.arrays"]


def test_the_core_never_imports_a_plugin():
    bad = [(m, t) for m, ts in _graph().items() if m.startswith("cardiomesh_cli")
           for t in ts if t.startswith("cardiomesh_plugins")]
    assert bad == []


def test_layers_point_one_way():
    """kernels import no algorithm and no command-layer module; algorithms import no
    command-layer module (options, cli, registry, pipeline: typer and files)."""
    command_layer = ("cardiomesh_cli.options", "cardiomesh_cli.cli", "cardiomesh_cli.registry",
                     "cardiomesh_cli.pipeline", "cardiomesh_cli.reference")
    bad = []
    for m, ts in _graph().items():
        for t in ts:
            command = any(t == c or t.startswith(c + ".") for c in command_layer)
            if m.startswith("cardiomesh_cli.kernels") and (t.startswith("cardiomesh_cli.algorithms") or command):
                bad.append((m, t))
            if m.startswith("cardiomesh_cli.algorithms") and command:
                bad.append((m, t))
    assert bad == []
