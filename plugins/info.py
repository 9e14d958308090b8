"""cardiomesh info: describe a mesh (counts, tags, arrays, topology, rings, quality)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import InputFile, Json, TagsArray


def _arrays(data: dict, where: str) -> list[dict]:
    import numpy as np

    out = []
    for name, a in sorted(data.items()):
        a = np.asarray(a)
        rec = {"name": name, "location": where, "dtype": str(a.dtype), "shape": list(a.shape)}
        if a.dtype.kind in "fiub" and a.size:
            with np.errstate(invalid="ignore"):
                vals = a.astype(float)
                if a.ndim > 1 and a.shape[1] > 1:
                    vals = np.linalg.norm(vals.reshape(len(a), -1), axis=1)
                    rec["range_of"] = "magnitude"
                rec["min"], rec["max"] = float(np.nanmin(vals)), float(np.nanmax(vals))
        out.append(rec)
    return out


def describe(mesh, self_intersections: bool = True) -> dict:
    """Everything ``info`` reports, as a JSON-ready dict."""
    import numpy as np

    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.kernels.quality import edge_lengths, summary, tet_quality, triangle_quality, hex_scaled_jacobian
    from cardiomesh_cli.kernels.rings import extract_rings
    from cardiomesh_cli.validate import (DEFAULT_CHECK, SurfaceFacts, surface_failures, tet_face_counts, unit_hint,
                                         volume_failures)

    from cardiomesh_cli.io.tagnames import get as tag_names

    names = tag_names(mesh)
    b = mesh.bounds()
    d: dict = {"kind": mesh.kind, "points": mesh.n_points,
               "bounds": {"min": b[0].tolist(), "max": b[1].tolist()},
               "diagonal": mesh.diagonal(), "tags_array": mesh.tags_source}
    hint = unit_hint(mesh)
    d["unit_hint"] = hint
    finite = bool(np.all(np.isfinite(mesh.points)))
    if isinstance(mesh, Surface):
        s = mesh
        f = SurfaceFacts(s)
        d["cells"] = {"triangle": s.n_cells}
        areas = topology.triangle_areas(s.points, s.triangles) if finite else np.full(s.n_cells, np.nan)
        d["area"] = float(np.nansum(areas))
        if s.tags is not None:
            u, c = np.unique(s.tags, return_counts=True)
            d["tags"] = [{"tag": int(t), "cells": int(n), "area": float(np.nansum(areas[s.tags == t]))} for t, n in zip(u, c)]
        else:
            d["tags"] = []
        d["arrays"] = _arrays(s.point_data, "point") + _arrays(s.cell_data, "cell")
        ncomp, _ = f.components
        e = f.edges
        d["topology"] = {
            "closed": f.closed, "boundary_edges": int((e.counts == 1).sum()),
            "manifold": int((e.counts > 2).sum()) == 0, "nonmanifold_edges": int((e.counts > 2).sum()),
            "consistently_oriented": not bool(e.inconsistent.any()), "inconsistent_edges": int(e.inconsistent.sum()),
            "components": int(ncomp),
            "signed_volume": f.signed_volume if finite else None,
            "outward": (bool((f.component_volumes > 0).all()) if f.closed and finite and not e.inconsistent.any() else None),
            "euler_characteristic": int(s.n_points - len(e.counts) + s.n_cells),
        }
        d["rings"] = [r.as_dict() for r in extract_rings(s)] if (e.counts == 1).any() and finite else []
        if finite:
            d["quality"] = {"triangle": summary(triangle_quality(s.points, s.triangles)),
                            "edge_length": summary(edge_lengths(s.points, s.triangles))}
        checks = list(DEFAULT_CHECK)
        if not self_intersections:
            checks.remove("no_self_intersections")
        d["defects"] = surface_failures(s, checks, f)
        if self_intersections and finite and int((e.counts > 2).sum()) == 0:
            d["self_intersections"] = int(len(f.self_intersections))
        else:
            d["self_intersections"] = None
    else:
        m = mesh
        d["cells"] = {m.cell_type: m.n_cells, m.face_type: m.n_faces}
        if m.cell_type == "tetra" and finite:
            vol = topology.tet_volumes(m.points, m.cells)
            d["volume"] = float(np.abs(vol).sum())
            d["quality"] = {"tetra": summary(tet_quality(m.points, m.cells, vol)),
                            "edge_length": summary(edge_lengths(m.points, m.cells))}
        elif finite:
            sj = hex_scaled_jacobian(m.points, m.cells)
            d["quality"] = {"hex_scaled_jacobian": summary(sj)}
            vol = None
        else:
            vol = None
        if m.volume_tags is not None:
            u, c = np.unique(m.volume_tags, return_counts=True)
            d["volume_tags"] = [{"tag": int(t), "cells": int(n),
                                 **({"volume": float(np.abs(vol[m.volume_tags == t]).sum())} if m.cell_type == "tetra" and finite else {})}
                                for t, n in zip(u, c)]
        else:
            d["volume_tags"] = []
        if m.face_tags is not None and m.n_faces:
            u, c = np.unique(m.face_tags, return_counts=True)
            fa = (topology.triangle_areas(m.points, m.faces) if m.face_type == "triangle" and finite else None)
            d["tags"] = [{"tag": int(t), "cells": int(n),
                          **({"area": float(fa[m.face_tags == t].sum())} if fa is not None else {})} for t, n in zip(u, c)]
        else:
            d["tags"] = []
        d["arrays"] = _arrays(m.point_data, "point") + _arrays(m.cell_data, "cell") + _arrays(m.face_data, "face")
        d["topology"] = {}
        if m.cell_type == "tetra":
            n_bf, n_over = tet_face_counts(m)
            d["topology"] = {"boundary_faces_of_tets": n_bf, "nonconforming_faces": n_over}
        d["defects"] = volume_failures(m, ["finite", "no_inverted", "no_degenerate", "no_duplicate_cells", "conforming"],
                                       volumes=vol if m.cell_type == "tetra" and finite else None)
        d["rings"] = []
        d["self_intersections"] = None
    for key in ("tags", "volume_tags"):
        for r in d.get(key) or []:
            if r["tag"] in names:
                r["name"] = names[r["tag"]]
    d["tag_names"] = {str(t): n for t, n in sorted(names.items())}
    return d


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
                command=_make_command(), function=describe, requires={"input": ("mesh",)}, outputs=())
