"""The HTML quality report (``cardiomesh report``): per mesh, pictures by tag, size
field and fibres, a table of tags with areas and volumes, quality and edge-length
histograms, the validation checks and the provenance, in one self-contained file
(pictures embedded as base64 PNG).  matplotlib and the renderer are imported inside
the functions."""

from __future__ import annotations

from pathlib import Path

SIZE_ARRAY_NAMES = ("h", "hhat", "h_smooth", "size", "mesh_size", "sizing")
SURFACE_CHECKS = ["closed", "manifold", "oriented", "no_degenerate", "no_duplicate_cells", "tags"]
VOLUME_CHECKS = ["no_inverted", "conforming", "tagged"]


def _png_b64(img) -> str:
    import base64
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.image as mpimg

    buf = io.BytesIO()
    mpimg.imsave(buf, img, format="png")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figure_b64(fig) -> str:
    """A matplotlib figure as base64 PNG (no Software tag: the same bytes every run), closed."""
    import base64
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _hist_b64(values, title: str, xlabel: str, bins: int = 40) -> str:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(4.6, 3.0), dpi=100)
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    span = None
    if v.size:
        lo, hi = float(v.min()), float(v.max())
        pad = 1e-6 * max(1.0, abs(hi))
        if hi - lo <= pad:  # (nearly) one value: numpy cannot make `bins` finite-sized bins of it
            bins, span = 1, (lo - pad, hi + pad)
    ax.hist(v, bins=bins, range=span, color="#1f77b4", edgecolor="white", linewidth=0.4)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel, fontsize=9)
    ax.set_ylabel("count", fontsize=9)
    ax.set_yscale("log")
    ax.tick_params(labelsize=8)
    return _figure_b64(fig)


def _fibre_hist_b64(depth, helix) -> str:
    """Helix angle of the fibres against the transmural depth (2-D histogram)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(4.6, 3.0), dpi=100)
    ok = np.isfinite(depth) & np.isfinite(helix)
    ax.hist2d(np.asarray(depth)[ok], np.asarray(helix)[ok], bins=(20, 36), range=((0, 1), (-90, 90)), cmap="viridis",
              cmin=1)
    ax.set_title("fibre helix angle across the wall", fontsize=10)
    ax.set_xlabel("transmural depth (0 endo, 1 epi)", fontsize=9)
    ax.set_ylabel("helix angle (degrees)", fontsize=9)
    ax.tick_params(labelsize=8)
    return _figure_b64(fig)


#: (transmural, apico-basal) point arrays written by 'fibers --save-fields' and 'coordinates'
FIBRE_FIELDS = (("ldrb_epi", "ldrb_apex_base"), ("uvc_rho", "uvc_z"))


def fibre_angles(mesh):
    """(depth, helix angle in degrees) per fibre of a tet mesh that has fibres and a
    transmural and apico-basal field, else None."""
    import numpy as np

    from .algorithms.fibers import transmural_helix
    from .render import FIBRE_COLORS

    if getattr(mesh, "cell_type", None) != "tetra":
        return None
    fields = next(((t, a) for t, a in FIBRE_FIELDS if t in mesh.point_data and a in mesh.point_data), None)
    if fields is None:
        return None
    t, a = (np.asarray(mesh.point_data[k], float).reshape(-1) for k in fields)
    for name in FIBRE_COLORS:
        for space, data in (("point", mesh.point_data), ("cell", mesh.cell_data)):
            if name in data:
                f = np.asarray(data[name], float).reshape(-1, 3)
                depth = t if space == "point" else t[mesh.cells].mean(1)
                return depth, transmural_helix(mesh, f, space, t, a)
    return None


def _provenance(mesh, path: Path):
    import json

    from .io import read_header_provenance

    text = mesh.field_data.get("cardiomesh_provenance") or read_header_provenance(path)
    side = path.with_name(path.name + ".json")
    if text:
        try:
            return json.loads(text), "file metadata"
        except ValueError:
            pass
    if side.is_file():
        try:
            return json.loads(side.read_text()).get("provenance"), side.name
        except ValueError:
            return None, None
    return None, None


def mesh_section(mesh, path: Path, *, size_array: str | None = None, picture_size=(640, 480),
                 self_intersections_limit: int = 200_000) -> dict:
    """Everything the report shows for one mesh, as data (pictures base64 PNG)."""
    import numpy as np

    from .kernels import quality, topology
    from .mesh import Surface
    from .render import array_names, render, tag_colors
    from .validate import failures_each

    sec: dict = {"path": str(path), "name": path.name}
    pics = []
    is_surface = isinstance(mesh, Surface)
    if is_surface:
        sec["kind"] = "surface"
        sec["counts"] = {"points": mesh.n_points, "triangles": mesh.n_cells}
        areas = topology.triangle_areas(mesh.points, mesh.triangles)
        rows = []
        if mesh.tags is not None:
            for t in topology.unique_sorted(mesh.tags):
                sel = mesh.tags == t
                rows.append({"tag": int(t), "kind": "surface", "cells": int(sel.sum()), "area": float(areas[sel].sum())})
        sec["tags"] = rows
        sec["totals"] = {"area": float(areas.sum())}
        if mesh.n_cells and not (topology.edge_info(mesh.triangles).counts == 1).any():  # closed
            sec["totals"]["enclosed volume"] = float(topology.signed_volume(mesh.points, mesh.triangles))
        q = quality.triangle_quality(mesh.points, mesh.triangles)
        qname = "triangle quality (4√3·area / Σ edge²)"
        edges = quality.edge_lengths(mesh.points, mesh.triangles)
        checks = list(SURFACE_CHECKS) + (["no_self_intersections"] if mesh.n_cells <= self_intersections_limit else [])
    else:
        sec["kind"] = f"volume ({mesh.cell_type})"
        sec["counts"] = {"points": mesh.n_points, mesh.cell_type: mesh.n_cells, mesh.face_type + "s (boundary)": mesh.n_faces}
        rows = []
        if mesh.cell_type == "tetra":
            vols = np.abs(topology.tet_volumes(mesh.points, mesh.cells))
        else:  # hexahedra: 6 tets each (exact for planar faces)
            c = mesh.cells
            split = np.array([[0, 1, 3, 4], [1, 2, 3, 6], [1, 3, 4, 6], [3, 4, 6, 7], [1, 4, 5, 6], [2, 3, 6, 7]])
            vols = np.abs(topology.tet_volumes(mesh.points, c[:, split].reshape(-1, 4))).reshape(-1, 6)[:, :5].sum(1)
        if mesh.volume_tags is not None:
            for t in topology.unique_sorted(mesh.volume_tags):
                sel = mesh.volume_tags == t
                rows.append({"tag": int(t), "kind": "volume", "cells": int(sel.sum()), "volume": float(vols[sel].sum())})
        if mesh.n_faces and mesh.face_tags is not None:
            f = mesh.faces
            tri = f if f.shape[1] == 3 else np.vstack([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
            a = topology.triangle_areas(mesh.points, tri)
            if f.shape[1] == 4:
                a = a[:len(f)] + a[len(f):]
            for t in topology.unique_sorted(mesh.face_tags):
                sel = mesh.face_tags == t
                rows.append({"tag": int(t), "kind": "surface", "cells": int(sel.sum()), "area": float(a[sel].sum())})
        sec["tags"] = rows
        sec["totals"] = {"volume": float(vols.sum())}
        if mesh.cell_type == "tetra":
            q = quality.tet_quality(mesh.points, mesh.cells)
            qname = "tetrahedron quality (mean ratio)"
        else:
            q = quality.hex_scaled_jacobian(mesh.points, mesh.cells)
            qname = "hexahedron minimum scaled Jacobian"
        edges = quality.edge_lengths(mesh.points, mesh.cells)
        checks = VOLUME_CHECKS
    sec["quality"] = {"measure": qname, **quality.summary(q)}
    sec["edges"] = quality.summary(edges)
    sec["checks"] = {}
    for c, problems in failures_each(mesh, checks).items():  # each result names its requirement
        sec["checks"][c] = "ok" if not problems else "; ".join(problems)
    sec["histograms"] = [_hist_b64(q, qname, "quality"), _hist_b64(edges, "edge length", "length (mesh units)")]
    # pictures
    pics.append(("tags", render(mesh, color="tags", size=picture_size)))
    if not is_surface:
        c = mesh.points.mean(0)
        pics.append(("tags, clipped at the centre (normal +y)",
                     render(mesh, color="tags", clip=(c, np.array([0.0, 1.0, 0.0])), size=picture_size)))
    names = array_names(mesh)
    field = size_array if size_array else next((n for n in SIZE_ARRAY_NAMES if n in names), None)
    if field is not None:
        if field not in names:
            from .errors import InputError

            raise InputError(f"no array {field!r} for the size-field picture", path,
                             hint="arrays: " + (", ".join(names) or "none"))
        pics.append((f"size field {field}", render(mesh, color=field, size=picture_size)))
    from .render import FIBRE_COLORS

    if not is_surface and any(n in names for n in FIBRE_COLORS):
        c = mesh.points.mean(0)
        pics.append(("fibres, clipped at the centre (normal +y)",
                     render(mesh, color="fiber", clip=(c, np.array([0.0, 1.0, 0.0])), size=picture_size)))
        fa = fibre_angles(mesh)
        if fa is not None:
            sec["histograms"].append(_fibre_hist_b64(*fa))
    sec["pictures"] = [(label, _png_b64(img)) for label, img in pics]
    colors = tag_colors([r["tag"] for r in rows]) if rows else {}
    for r in rows:
        r["color"] = "#%02x%02x%02x" % colors[r["tag"]]
    sec["arrays"] = names
    sec["provenance"], sec["provenance_source"] = _provenance(mesh, path)
    return sec


def _html(sections: list[dict], title: str) -> str:
    import html
    import json

    from . import __version__

    e = html.escape

    def num(v):
        return f"{v:.6g}" if isinstance(v, float) else str(v)

    parts = [f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1400px; color: #222; }}
h2 {{ border-bottom: 2px solid #ddd; padding-bottom: .2em; margin-top: 2em; }}
table {{ border-collapse: collapse; margin: .5em 0 1em; font-size: 14px; }}
td, th {{ border: 1px solid #ccc; padding: 3px 9px; text-align: right; }}
th {{ background: #f4f4f4; }} td.l, th.l {{ text-align: left; }}
.swatch {{ display: inline-block; width: 1em; height: 1em; vertical-align: middle; border: 1px solid #555; }}
figure {{ display: inline-block; margin: 0 1em 1em 0; }} figcaption {{ font-size: 13px; color: #555; }}
pre {{ background: #f7f7f7; padding: 1em; font-size: 12px; overflow-x: auto; }}
.ok {{ color: #2a7; }} .bad {{ color: #c22; font-weight: bold; }}
</style></head><body>
<h1>{e(title)}</h1>
<p>cardiomesh {e(__version__)} — {len(sections)} mesh{'es' if len(sections) != 1 else ''}</p>
"""]
    for sec in sections:
        parts.append(f"<section><h2>{e(sec['name'])}</h2>")
        parts.append(f"<p>{e(sec['kind'])}: " + ", ".join(f"{e(str(v))} {e(k)}" for k, v in sec["counts"].items()) + "</p>")
        for label, b64 in sec["pictures"]:
            parts.append(f'<figure><img alt="{e(label)}" src="data:image/png;base64,{b64}"><figcaption>{e(label)}</figcaption></figure>')
        parts.append("<h3>Tags</h3>")
        if sec["tags"]:
            parts.append('<table><tr><th class="l">tag</th><th class="l">on</th><th>cells</th><th>area</th><th>volume</th></tr>')
            for r in sec["tags"]:
                parts.append(f'<tr><td class="l"><span class="swatch" style="background:{r["color"]}"></span> {r["tag"]}</td>'
                             f'<td class="l">{e(r["kind"])}</td><td>{r["cells"]}</td>'
                             f'<td>{num(r["area"]) if "area" in r else ""}</td><td>{num(r["volume"]) if "volume" in r else ""}</td></tr>')
            parts.append("</table>")
        else:
            parts.append("<p>no tags</p>")
        parts.append("<p>" + ", ".join(f"{e(k)} {num(v)}" for k, v in sec["totals"].items()) + "</p>")
        parts.append("<h3>Quality</h3><table><tr><th class='l'>measure</th>" +
                     "".join(f"<th>{k}</th>" for k in ("min", "p1", "p5", "median", "mean", "max")) + "</tr>")
        for label, d in ((sec["quality"]["measure"], sec["quality"]), ("edge length", sec["edges"])):
            parts.append(f"<tr><td class='l'>{e(label)}</td>" + "".join(f"<td>{num(d.get(k, ''))}</td>" for k in ("min", "p1", "p5", "median", "mean", "max")) + "</tr>")
        parts.append("</table>")
        for b64 in sec["histograms"]:
            parts.append(f'<figure><img alt="histogram" src="data:image/png;base64,{b64}"></figure>')
        parts.append("<h3>Checks</h3><ul>")
        for k, v in sec["checks"].items():
            cls = "ok" if v == "ok" else "bad"
            parts.append(f'<li>{e(k)}: <span class="{cls}">{e(v)}</span></li>')
        parts.append("</ul>")
        if sec["arrays"]:
            parts.append("<p>arrays: " + ", ".join(e(a) for a in sec["arrays"]) + "</p>")
        parts.append("<h3>Provenance</h3>")
        if sec["provenance"]:
            parts.append(f"<p>from {e(sec['provenance_source'])}</p><pre>{e(json.dumps(sec['provenance'], indent=2, sort_keys=True))}</pre>")
        else:
            parts.append("<p>none recorded (not written by cardiomesh)</p>")
        parts.append("</section>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def build_report(meshes: list[tuple[object, Path]], output: str | Path, *, title: str = "cardiomesh report",
                 size_array: str | None = None) -> Path:
    """Write the HTML report of ``meshes`` ((mesh, path) pairs) to ``output`` atomically."""
    from .io import atomic_write

    sections = [mesh_section(m, Path(p), size_array=size_array) for m, p in meshes]
    text = _html(sections, title)
    output = Path(output)
    atomic_write(output, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return output
