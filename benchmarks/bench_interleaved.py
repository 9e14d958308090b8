"""Whole-process ratios against vmtk 1.5.2, each cardiomesh command run alternately with
the vmtk script on the same input (round k: cardiomesh, then vmtk), so both see the same
machine: on a shared VM the speed of both drifts by up to 2× from one minute to the next
(steal time), and medians taken minutes apart give ratios off by as much.

    CARDIOMESH_VMTK_PYTHON=.venv-vmtk/bin/python .venv/bin/python benchmarks/bench_interleaved.py \
        [--sizes 100k,1M] [--rounds 5] [--only simple-array,clip-array,connectivity,thicken,curvature,curvature-discrete,surfaces]

Prints, per command and size, the median wall time of each over the rounds, the median
of the per-round ratios (vmtk / cardiomesh) and its range, the CPU times (user + system,
steadier under load) and cardiomesh's peak memory, with the load average before and after.
Inputs are those of bench_tag.py (simple-array, clip-array, connectivity), bench_size.py
(thicken, curvature) and bench_connect.py (surfaces), generated into a scratch folder.
``curvature`` is cardiomesh's default (a weighted quadric fit over 5 rings), ``curvature-discrete``
its one-ring operators (``--method discrete``), the same kind as vmtk's vtkCurvatures: both
against the same vmtk run.
Without vmtk only cardiomesh's times are printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchlib import parse_size, vmtk_python  # noqa: E402

CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]
ALL = ("simple-array", "clip-array", "connectivity", "thicken", "curvature", "curvature-discrete", "surfaces")


def _run(cmd, cwd=None, timeout=600.0):
    """(wall s, CPU s of the children, peak MB) of one run; raises on failure."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wrap = ["/usr/bin/time", "-f", "PEAK_KB=%M"] if os.access("/usr/bin/time", os.X_OK) else []
    t0 = time.perf_counter()
    r = subprocess.run(wrap + list(cmd), capture_output=True, text=True, cwd=cwd, timeout=timeout,
                       env=dict(os.environ, PYTHONWARNINGS="ignore"))
    dt = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd[:4]))}: {(r.stderr.strip().splitlines() or ['failed'])[-1]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    peak = next((int(x.split("=")[1]) / 1024 for x in r.stderr.splitlines() if x.startswith("PEAK_KB=")), None)
    return dt, cpu, peak


def _inputs(n: int, d: Path, only):
    """{name: (cardiomesh args, vmtk args or None)} for the commands asked, inputs written to ``d``."""
    import bench_connect
    import bench_size
    import bench_tag
    from cardiomesh_cli.algorithms.surface_thickness import thickness_field
    from cardiomesh_cli.io import write_mesh

    vpy = vmtk_python()
    vmtk = [vpy, str(Path(vpy).parent / "vmtk")] if vpy else None
    cases = {}
    if {"simple-array", "clip-array", "connectivity"} & set(only):
        bench_tag.make_inputs(n, d)
        S, V = str(d / "surf.vtp"), str(d / "surf_vmtk.vtp")
        cases["simple-array"] = (["tag", "simple-array", S, "--array", "f", "--value", "8", "-o", str(d / "o_s.vtp")],
                                 ["vmtksurfacetagger", "-ifile", V, "-method", "array", "-array", "f", "-value", "8",
                                  "-ofile", str(d / "v_s.vtp")])
        cases["clip-array"] = (["tag", "clip-array", S, "--array", "f", "--value", "8", "-o", str(d / "o_c.vtp")],
                               ["vmtksurfacetagger", "-ifile", V, "-method", "cliparray", "-array", "f", "-value", "8",
                                "-ofile", str(d / "v_c.vtp")])
        if "connectivity" in only:
            # each on its own clip-array output, made once here
            _run(CARDIOMESH + cases["clip-array"][0] + ["--force", "-q"])
            if vmtk:
                _run(vmtk + cases["clip-array"][1], cwd=d)
            cases["connectivity"] = (["tag", "connectivity", str(d / "o_c.vtp"), "-o", str(d / "o_n.vtp")],
                                     ["vmtksurfacetagger", "-ifile", str(d / "v_c.vtp"), "-method", "connectivity",
                                      "-ofile", str(d / "v_n.vtp")])
    if "thicken" in only:
        shell = bench_size.make_shell(n)
        shell.point_data["thickness"] = thickness_field(shell.points, shell.triangles, shell.tags, [1], [2]).thickness
        write_mesh(shell, d / "shell.vtp")
        cases["thicken"] = (["thicken", str(d / "shell.vtp"), "--min", "1.5", "-o", str(d / "o_k.vtp")],
                            ["vmtksurfacethickening", "-ifile", str(d / "shell.vtp"), "-thicknessarray", "thickness",
                             "-threshold", "1.5", "-ofile", str(d / "v_k.vtp")])
    if {"curvature", "curvature-discrete"} & set(only):
        write_mesh(bench_size.make_cap_sphere(n), d / "cap.vtp")
        vcurv = ["vmtksurfacecurvature", "-ifile", str(d / "cap.vtp"), "-type", "mean", "-ofile", str(d / "v_v.vtp")]
        cases["curvature"] = (["curvature", str(d / "cap.vtp"), "--kind", "mean", "--name", "c", "-o", str(d / "o_v.vtp")],
                              vcurv)
        # the same kind of operator as vtkCurvatures (vmtk's): one ring, no fit
        cases["curvature-discrete"] = (["curvature", str(d / "cap.vtp"), "--kind", "mean", "--method", "discrete",
                                        "--name", "c", "-o", str(d / "o_w.vtp")], vcurv)
    if "surfaces" in only:
        a = bench_connect.half(bench_connect.ellipsoid(n, (24, 12, 12)), True, 0.0, 1)
        b = bench_connect.half(bench_connect.ellipsoid(n, (14, 11, 11), (-3.0, 0, 0)), False, -3.0, 2)
        write_mesh(a, d / "lv.vtp", tags_array="CellEntityIds")
        write_mesh(b, d / "la.vtp", tags_array="CellEntityIds")
        cases["surfaces"] = (["connect", "surfaces", str(d / "lv.vtp"), str(d / "la.vtp"), "-o", str(d / "o_u.vtp")],
                             ["vmtksurfaceconnector", "-ifile", str(d / "lv.vtp"), "-i2file", str(d / "la.vtp"),
                              "-ofile", str(d / "v_u.vtp")])
    return {k: (cm, vm if vmtk else None) for k, (cm, vm) in cases.items() if k in only}, vmtk


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100k,1M", help="comma-separated triangle counts (k, M suffixes)")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds per command (the medians are shown)")
    ap.add_argument("--only", default=",".join(ALL), help="comma-separated: " + ", ".join(ALL))
    args = ap.parse_args(argv)
    from rich.console import Console
    from rich.table import Table

    only = [o.strip() for o in args.only.split(",") if o.strip()]
    unknown = set(only) - set(ALL)
    if unknown:
        ap.error(f"unknown command(s): {', '.join(sorted(unknown))}")
    load0 = os.getloadavg()
    table = Table(title=f"cardiomesh vs vmtk 1.5.2, whole processes run alternately ({args.rounds} rounds; "
                        "medians; ratio = vmtk / cardiomesh per round, median \\[min–max])")
    for col in ("command", "triangles", "cardiomesh s", "vmtk s", "ratio", "CPU s (cm / vmtk)", "CPU ratio", "cm MB"):
        table.add_column(col, justify="left" if col == "command" else "right")
    for n in [parse_size(x) for x in args.sizes.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            cases, vmtk = _inputs(n, d, only)
            for name in only:
                cm, vm = cases[name]
                walls, cpus, vwalls, vcpus, peaks = [], [], [], [], []
                for _ in range(max(1, args.rounds)):
                    w, c, p = _run(CARDIOMESH + cm + ["--force", "-q"])
                    walls.append(w)
                    cpus.append(c)
                    peaks.append(p or 0.0)
                    if vm:
                        w, c, _ = _run(vmtk + vm, cwd=d)   # vmtk's tagger writes into its working folder
                        vwalls.append(w)
                        vcpus.append(c)
                med = lambda x: float(np.median(x)) if x else None   # noqa: E731
                if vm:
                    r = np.array(vwalls) / np.array(walls)
                    rc = np.array(vcpus) / np.array(cpus)
                    ratio, cratio = f"{np.median(r):.1f}× [{r.min():.1f}–{r.max():.1f}]", f"{np.median(rc):.1f}×"
                else:
                    ratio = cratio = "–"
                table.add_row(name, f"{n:,}", f"{med(walls):.2f}", f"{med(vwalls):.2f}" if vm else "–", ratio,
                              f"{med(cpus):.2f} / {med(vcpus):.2f}" if vm else f"{med(cpus):.2f}", cratio,
                              f"{max(peaks):.0f}")
                print(f"{name} {n}: {walls} vs {vwalls}", file=sys.stderr, flush=True)
    con = Console(width=170)
    con.print(table)
    load1 = os.getloadavg()
    con.print(f"load average (1, 5, 15 min): before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
              f"after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
