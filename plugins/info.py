"""cardiomesh info: describe a mesh (counts, tags, arrays, topology, rings, quality).

The facts are computed by :func:`cardiomesh_cli.summary.describe`; this module prints them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import InputFile, Json, TagsArray


def _print_tables(path: Path, d: dict) -> None:
    from rich.table import Table

    from cardiomesh_cli.console import out_console

    con = out_console()
    cells = ", ".join(f"{n} {k}" for k, n in d["cells"].items() if n)
    con.print(f"[bold]{path}[/]: {d['kind']}, {d['points']} points, {cells}")
    b = d["bounds"]
    con.print(f"bounds {[round(x, 4) for x in b['min']]} .. {[round(x, 4) for x in b['max']]}, diagonal {d['diagonal']:.4g}")
    if d.get("unit_hint"):
        con.print(f"[yellow]unit hint:[/] {d['unit_hint']}")
    if d.get("tags_array"):
        con.print(f"tags from cell array '{d['tags_array']}'")
    for key, title, measure in (("volume_tags", "volume tags", "volume"), ("tags", "tags", "area")):
        rows = d.get(key) or []
        if rows:
            t = Table(title=title)
            named = any("name" in r for r in rows)
            t.add_column("tag", justify="right")
            if named:
                t.add_column("name")
            t.add_column("cells", justify="right")
            t.add_column(measure, justify="right")
            for r in rows:
                t.add_row(str(r["tag"]), *([r.get("name", "")] if named else []), str(r["cells"]),
                          f"{r[measure]:.6g}" if measure in r else "")
            con.print(t)
    if d["arrays"]:
        t = Table(title="arrays")
        for c in ("name", "on", "dtype", "shape", "min", "max"):
            t.add_column(c)
        for a in d["arrays"]:
            t.add_row(a["name"], a["location"], a["dtype"], "x".join(map(str, a["shape"])),
                      f"{a['min']:.6g}" if "min" in a else "", f"{a['max']:.6g}" if "max" in a else "")
        con.print(t)
    if d["topology"]:
        t = Table(title="topology")
        t.add_column("property")
        t.add_column("value")
        for k, v in d["topology"].items():
            t.add_row(k.replace("_", " "), "" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))
        if d.get("self_intersections") is not None:
            t.add_row("self-intersecting triangle pairs", str(d["self_intersections"]))
        con.print(t)
    if d["rings"]:
        t = Table(title="boundary rings")
        for c in ("label", "points", "tag", "perimeter", "centroid"):
            t.add_column(c)
        for r in d["rings"]:
            t.add_row(r["label"], str(r["points"]), "" if r["tag"] is None else str(r["tag"]),
                      f"{r['perimeter']:.4g}", str([round(x, 3) for x in r["centroid"]]))
        con.print(t)
    if d.get("quality"):
        t = Table(title="quality")
        for c in ("measure", "min", "p1", "p5", "median", "mean", "max"):
            t.add_column(c)
        for k, s in d["quality"].items():
            if s:
                t.add_row(k.replace("_", " "), *(f"{s[c]:.4g}" for c in ("min", "p1", "p5", "median", "mean", "max")))
        con.print(t)
    if d["defects"]:
        con.print("[red]defects:[/]")
        for p in d["defects"]:
            con.print(f"  - {p}")
    else:
        con.print("[green]no defects found[/]")


def _make_command():
    def info(
        input: InputFile,
        json_output: Json = False,
        tags_array: TagsArray = None,
        skip_self_intersections: Annotated[bool, typer.Option("--skip-self-intersections", help="Skip the self-intersection test (the slowest check on large surfaces).")] = False,
    ):
        """Describe a mesh: counts, cell types, tags with counts and area/volume per
        tag, arrays with shape and range, bounding box and unit hint, closed /
        manifold / oriented, components, boundary rings (label, points, perimeter,
        centroid), element quality and self-intersections.

        Defects are described (exit 0); exit 2 only when the file cannot be read
        as a mesh at all.
        """
        from cardiomesh_cli.options import load_mesh

        mesh = load_mesh(input, tags_array)  # applies --tag-names
        from cardiomesh_cli.summary import describe

        d = describe(mesh, self_intersections=not skip_self_intersections)
        d["file"] = str(input)
        from cardiomesh_cli.options import sidecar_matches, sidecar_path

        matches = sidecar_matches(input)
        if matches is not None or sidecar_path(input).is_file():
            d["sidecar"] = {"path": sidecar_path(input).name, "matches": matches}
        if matches is False:  # e.g. a kill between two writes of an older cardiomesh
            d["defects"].append(f"the sidecar {sidecar_path(input).name} describes another file (its sha256 differs)")
        if json_output:
            print(json.dumps(d, indent=2))
        else:
            _print_tables(input, d)

    return info


plugin = Plugin(path="info", summary="Describe a mesh: counts, tags, arrays, topology, rings, quality.",
                command=_make_command(), function="cardiomesh_cli.summary:describe", requires={"input": ("mesh",)}, outputs=())
