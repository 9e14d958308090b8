"""Timing of remesh and the connect commands at ~10k / ~100k / ~1M triangles.

    .venv/bin/python benchmarks/bench_connect.py [--sizes 10k,100k,1M] [--timeout 300] [--only remesh,boolean]
    CARDIOMESH_VMTK_PYTHON=/work/vmtk-venv/bin/python .venv/bin/python benchmarks/bench_connect.py --sizes 10k,100k

Each cardiomesh command runs file to file in a subprocess ("command s": start-up
and I/O included); "algorithm s" is the same work in-process without I/O.  When
``CARDIOMESH_VMTK_PYTHON`` names a Python with vmtk 1.5.2 the vmtk script runs
on the same input files (``python -m vmtk.<script>``, whole run) and "ratio" is
vmtk / cardiomesh command.  For remesh, "MMG direct" is one bare mmgpy call
with the same options on the same mesh and "overhead" cardiomesh / MMG.

Inputs (generated, mm): geodesic spheres scaled to ellipsoids (near-equilateral
triangles).  remesh: the epicardium-like ellipsoid (24, 12, 12) remeshed at the
edge length of its own triangles.  surfaces: two open half ellipsoids facing
each other across a 3 mm gap.  boolean: a closed ellipsoid (24, 12, 12) minus a
closed ellipsoid (20, 8, 8) shifted 6 mm along −x that pokes out of it, ε = h.
harmonic: a half ellipsoid (14, 9, 9) moved and rotated, attached onto the open
half ellipsoid (24, 12, 12).  Sizes are the input triangle count of each surface.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from benchlib import parse_size, timed_peak  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]




def ellipsoid(n_tris: int, radii, centre=(0.0, 0.0, 0.0)):
    from bench_tag import geodesic_sphere
    from cardiomesh_cli.mesh import Surface

    P, T = geodesic_sphere(n_tris)
    return Surface(P * np.asarray(radii, float) + np.asarray(centre, float), T, np.ones(len(T), np.int32))


def half(s, keep_above: bool, x: float = 0.0, tag: int = 1):
    """Exact cut at the plane x = const (levelset kernel)."""
    from cardiomesh_cli.kernels.levelset import clip_surface

    part, _ = clip_surface(s, s.points[:, 0] - x, 0.0, keep="above" if keep_above else "below")
    part.tags = np.full(part.n_cells, tag, np.int32)
    return part


def edge_for(s, n_tris: int) -> float:
    from cardiomesh_cli.kernels.topology import triangle_areas

    A = triangle_areas(s.points, s.triangles).sum()
    return float(np.sqrt(4 * A / (np.sqrt(3) * n_tris)))




def out_facts(path, tags_array=None):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.quality import triangle_quality
    from cardiomesh_cli.validate import failures

    try:
        s = read_mesh(path, tags_array)
    except Exception:  # noqa: BLE001 - a benchmark reports, it does not fail
        try:
            s = read_mesh(path)   # vmtk drops the tags array on some outputs
        except Exception:  # noqa: BLE001
            return "unreadable"
    q = float(triangle_quality(s.points, s.triangles).min())
    bad = failures(s, ["manifold", "no_degenerate"])
    return f"{s.n_cells:,} tris, min q {q:.2f}" + (f", {bad[0][:40]}" if bad else "")


def vmtk_row(vpy: str, script: str, args: list[str], out: Path, t_cmd, timeout: float, fmt: str = "{:.1f}× slower"):
    """Run a vmtk script (its output ``out``) and give its table row against ``t_cmd``."""
    t_vm, verr, mb = timed_peak([vpy, "-m", f"vmtk.{script}", *args, "-ofile", str(out)], timeout)
    return (f"  {script}", t_vm, verr, None, None, fmt.format(t_vm / t_cmd) if (t_vm and t_cmd) else "",
            out_facts(out, "CellEntityIds") if t_vm else "", peak_note(mb).lstrip("; "))


def peak_note(mb) -> str:
    """The whole command's peak resident memory, for the note column."""
    return f"; peak {mb:.0f} MB" if mb else ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10k,100k,1M", help="comma-separated triangle counts (k, M suffixes)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per command (cardiomesh and vmtk)")
    ap.add_argument("--only", default="", help="comma-separated: remesh, surfaces, boolean, harmonic")
    ap.add_argument("--vmtk-max", default="100k", help="largest size at which vmtk is run")
    ap.add_argument("--commands-only", action="store_true",
                    help="skip the in-process algorithm timings (MMG direct is still run for remesh)")
    args = ap.parse_args(argv)
    from rich.console import Console
    from rich.table import Table

    from cardiomesh_cli.io import read_mesh, write_mesh

    vpy = os.environ.get("CARDIOMESH_VMTK_PYTHON")
    vmax = parse_size(args.vmtk_max)
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    only = {o.strip() for o in args.only.split(",") if o.strip()}
    table = Table(title="cardiomesh connect / remesh" + (" vs vmtk 1.5.2" if vpy else " (vmtk not configured)"))
    for col in ("triangles", "command", "command s", "algorithm s", "reference s", "ratio", "result", "note"):
        table.add_column(col, justify="left" if col in ("command", "result", "note") else "right")
    con = Console(width=170)
    for n in [parse_size(x) for x in args.sizes.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            rows = []
            if not only or "remesh" in only:
                import mmgpy  # noqa: F401  (import cost outside both timings)

                from cardiomesh_cli.algorithms.remeshing import mmgs_remesh, remesh_surface

                s = ellipsoid(n, (24, 12, 12))
                h = edge_for(s, n)
                write_mesh(s, d / "epi.vtp", tags_array="CellEntityIds")
                t_cmd, err, mb = timed_peak(CARDIOMESH + ["remesh", str(d / "epi.vtp"), "--size", f"{h:.5f}", "-o",
                                                 str(d / "o_remesh.vtp")], args.timeout, env)
                t0 = time.perf_counter()
                if not args.commands_only:
                    remesh_surface(s, h)
                t_alg = time.perf_counter() - t0 if not args.commands_only else None
                t0 = time.perf_counter()
                mmgs_remesh(s.points, s.triangles, s.tags, h, hausdorff=0.1 * h, gradation=1.3)
                t_mmg = time.perf_counter() - t0
                rows.append(("remesh", t_cmd, err, t_alg, t_mmg,
                             f"{(t_alg or t_cmd) / t_mmg:.2f}× MMG direct" + ("" if t_alg else " (command)"),
                             out_facts(d / "o_remesh.vtp") if t_cmd else "", f"h = {h:.3f}" + peak_note(mb)))
                if vpy and n <= vmax:
                    rows.append(vmtk_row(vpy, "vmtksurfaceremeshing", ["-ifile", str(d / "epi.vtp"), "-elementsizemode",
                                         "edgelength", "-edgelength", f"{h:.5f}"], d / "v_remesh.vtp", t_cmd, args.timeout))
            if not only or "surfaces" in only:
                a = half(ellipsoid(n, (24, 12, 12)), True, 0.0, 1)
                b0 = ellipsoid(n, (14, 11, 11), (-3.0, 0, 0))
                b = half(b0, False, -3.0, 2)
                write_mesh(a, d / "lv.vtp", tags_array="CellEntityIds")
                write_mesh(b, d / "la.vtp", tags_array="CellEntityIds")
                t_cmd, err, mb = timed_peak(CARDIOMESH + ["connect", "surfaces", str(d / "lv.vtp"), str(d / "la.vtp"), "-o",
                                                 str(d / "o_surf.vtp")], args.timeout, env)
                from cardiomesh_cli.algorithms.surface_connection import surface_connection
                from cardiomesh_cli.kernels.rings import extract_rings

                t0 = time.perf_counter()
                if not args.commands_only:
                    surface_connection(a, extract_rings(a)[0], b, extract_rings(b)[0], 3)
                t_alg = time.perf_counter() - t0 if not args.commands_only else None
                rows.append(("connect surfaces", t_cmd, err, t_alg, None, "",
                             out_facts(d / "o_surf.vtp") if t_cmd else "", "result check incl. self-intersections" + peak_note(mb)))
                if vpy and n <= vmax:
                    rows.append(vmtk_row(vpy, "vmtksurfaceconnector", ["-ifile", str(d / "lv.vtp"), "-i2file", str(d / "la.vtp")],
                                         d / "v_surf.vtp", t_cmd, args.timeout, "{:.2f}×"))
            if not only or "boolean" in only:
                from cardiomesh_cli.algorithms.boolean_connection import boolean_connection

                s1 = ellipsoid(n, (24, 12, 12))
                s2 = ellipsoid(n, (20, 8, 8), (-6.0, 0, 0))
                h = edge_for(s1, n)
                write_mesh(s1, d / "epi_c.vtp", tags_array="CellEntityIds")
                write_mesh(s2, d / "endo_c.vtp", tags_array="CellEntityIds")
                t_cmd, err, mb = timed_peak(CARDIOMESH + ["connect", "boolean", str(d / "epi_c.vtp"), str(d / "endo_c.vtp"),
                                                 "--op", "difference", "--clip-distance", f"{2 * h:.5f}", "--size",
                                                 f"{h:.5f}", "-o", str(d / "o_bool.vtp")], args.timeout, env)
                t0 = time.perf_counter()
                if not args.commands_only:
                    boolean_connection(s1, s2, "difference", 2 * h, h)
                t_alg = time.perf_counter() - t0 if not args.commands_only else None
                rows.append(("connect boolean", t_cmd, err, t_alg, None, "",
                             out_facts(d / "o_bool.vtp") if t_cmd else "", f"h = {h:.3f}, ε = 2h" + peak_note(mb)))
                if vpy and n <= vmax:
                    rows.append(vmtk_row(vpy, "vmtksurfacebooleanconnector", ["-ifile", str(d / "epi_c.vtp"), "-i2file",
                                         str(d / "endo_c.vtp"), "-operation", "difference", "-threshold", f"{2 * h:.5f}",
                                         "-edgelength", f"{h:.5f}"], d / "v_bool.vtp", t_cmd, args.timeout))
            if not only or "harmonic" in only:
                from cardiomesh_cli.algorithms.harmonic_connection import harmonic_connection

                ref = half(ellipsoid(n, (24, 12, 12)), True, 0.0, 1)
                tin = half(ellipsoid(n, (14, 9, 9), (3.0, 0, 0)), False, 3.0, 2)
                a = np.radians(15)
                R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
                tin.points = (tin.points - [3.0, 0, 0]) @ R.T + [-2.0, 1.0, 0.5]
                h = edge_for(ref, n // 2)
                write_mesh(ref, d / "ref.vtp", tags_array="CellEntityIds")
                write_mesh(tin, d / "tin.vtp", tags_array="CellEntityIds")
                t_cmd, err, mb = timed_peak(CARDIOMESH + ["connect", "harmonic", str(d / "tin.vtp"), str(d / "ref.vtp"),
                                                 "--registration", "icp", "--size", f"{h:.5f}", "-o",
                                                 str(d / "o_harm.vtp")], args.timeout, env)
                t0 = time.perf_counter()
                if not args.commands_only:
                    harmonic_connection(tin, ref, registration="icp", size=h)
                t_alg = time.perf_counter() - t0 if not args.commands_only else None
                rows.append(("connect harmonic", t_cmd, err, t_alg, None, "",
                             out_facts(d / "o_harm.vtp") if t_cmd else "", f"h = {h:.3f}" + peak_note(mb)))
                if vpy and n <= vmax:
                    rows.append(vmtk_row(vpy, "vmtksurfaceharmonicconnector", ["-ifile", str(d / "tin.vtp"), "-rfile",
                                         str(d / "ref.vtp"), "-preicp", "1", "-remeshingedgelength", f"{h:.5f}"],
                                         d / "v_harm.vtp", t_cmd, args.timeout))
            for name, t_cmd, err, t_alg, t_ref, ratio, res, note in rows:
                table.add_row(f"{n:,}", name, f"{t_cmd:.2f}" if t_cmd else (err or "-"),
                              f"{t_alg:.2f}" if t_alg else "", f"{t_ref:.2f}" if t_ref else "", ratio, res, note)
    con.print(table)


if __name__ == "__main__":
    main()
