"""Benchmark: the packaged biventricular pipeline (`cardiomesh run biventricular`, Section 3.2)
end to end — total time, time per step, peak memory, output sizes.

Cases:
  sample   the pipeline's own input, the biv-wall sample at its default size (7k triangles)
  300k     `cardiomesh sample biv-wall --size 0.45` (~300k triangles, cached in --cache),
           sized for the paper's scale (~1M tetrahedra): Fig. 15 ends with 300k surface
           triangles and 1.1M tetrahedra.  Target (issue #16): ≤ 30 s end to end on 2 cores.

The table gives each step's wall time and CPU time (user + system of the process and
of its children that ended in the step: gmsh's and the fibres' forked children
included; on a shared machine the steadier figure), the sum of the steps before the
fibres (the paper's pipeline ends with tetmesh; the packaged one adds LDRB fibres),
and the total.

Each case runs in a fresh process (`cardiomesh run` in-process, one pipeline), so the
peak resident memory is that of the pipeline alone.  vmtk cannot run this pipeline
(vmtksurfacethickness crashes on current VTK, no TetGen in the PyPI wheel for
vmtkmeshgenerator), so there is no vmtk column.

With ``--repeat N`` each case runs N times and the median run (by total) is reported,
with every run's total and the load average before and after.

    .venv/bin/python benchmarks/bench_pipeline.py [--cases sample,300k] [--cache DIR] [--threads N] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = "biventricular"  # the packaged pipeline, by name

#: sizes for the paper's scale on the idealised wall: the 300k-triangle input is
#: remeshed to h ≈ 0.4-0.9 mm (no trabeculae here, so the surface needs fewer
#: triangles than Fig. 15's for the ~1M tetrahedra of the paper's final mesh)
PAPER_SCALE = {
    "thick_alpha": "0.154", "h_thick_min": "0.5", "h_thick_max": "0.92", "h_annulus": "0.4",
    "endo_curv": "curv:alpha=0.13,beta=-0.5,min=0.42,max=0.85",
    "endo_thick": "thickness:alpha=0.154,min=0.42,max=0.85",
    "hausdorff": "0.03",
}

CHILD = r"""
import json, sys, time
from cardiomesh_cli import console
console.set_quiet(True)
from cardiomesh_cli.pipeline import load_pipeline, run_pipeline, pipe_timings
spec, out, sets = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
import resource
def cpu():  # this process and its finished children (gmsh runs in forked children)
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))
# the CPU time of each step: the pipeline runs step k as console.step("step k/N ID (COMMAND)")
import contextlib, re
step_cpu, _step = {}, console.step
@contextlib.contextmanager
def step(description, *a, **kw):
    c = cpu()
    try:
        with _step(description, *a, **kw) as st:
            yield st
    finally:
        m = re.match(r"step \d+/\d+ (\S+) ", str(description))
        if m:
            step_cpu[m.group(1)] = cpu() - c
console.step = step
c0, t0 = cpu(), time.perf_counter()
pipe = load_pipeline(spec, sets)
written = run_pipeline(pipe, out)
total, total_cpu = time.perf_counter() - t0, cpu() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps({"total": total, "cpu": total_cpu, "steps": pipe_timings[pipe.name], "step_cpu": step_cpu,
                  "peak_rss_mb": peak, "written": [str(p) for p in written]}))
"""


def make_300k(cache: Path) -> Path:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / "biv_wall_300k.vtp"
    if not path.exists():
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", "sample", "biv-wall", "--size", "0.45", "-o", str(path), "-q"],
                       check=True)
        print(f"generated {path} in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return path


def run_case(name: str, sets: dict, outdir: Path) -> dict:
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(SPEC), str(outdir), json.dumps(sets)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"{name}: pipeline failed: {err.strip().splitlines()[-1] if err.strip() else proc.returncode}")
    res = json.loads(out.strip().splitlines()[-1])
    res["name"] = name
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="sample,300k", help="comma-separated: sample, 300k")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "cardiomesh-bench"),
                    help="folder for generated inputs (kept between runs)")
    ap.add_argument("--threads", default="2", help="tetmesh threads")
    ap.add_argument("--repeat", type=int, default=1, help="runs per case (the median run is reported)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    from cardiomesh_cli.io import read_mesh

    results = []
    for case in [c.strip() for c in args.cases.split(",") if c.strip()]:
        if case == "sample":
            sets = {"threads": args.threads}
        elif case == "300k":
            big = make_300k(Path(args.cache))
            sets = {"input": str(big), "rings_from": str(big), "threads": args.threads, **PAPER_SCALE}
        else:
            raise SystemExit(f"unknown case {case!r} (sample, 300k)")
        runs = []
        load_before = os.getloadavg()
        for _ in range(max(1, args.repeat)):
            with tempfile.TemporaryDirectory(prefix="bench-pipeline-") as tmp:
                res = run_case(case, sets, Path(tmp))
                src = read_mesh(sets["input"]) if "input" in sets else read_mesh(Path(tmp) / "biv_sized.vtp")
                sized = read_mesh(Path(tmp) / "biv_surface.vtp")
                tets = read_mesh(Path(tmp) / "biv_tets.vtu")
                res["input_triangles"] = src.n_cells
                res["surface_triangles"] = sized.n_cells
                res["tetrahedra"] = tets.n_cells
            runs.append(res)
        totals = [r["total"] for r in runs]
        res = sorted(runs, key=lambda r: r["total"])[(len(runs) - 1) // 2]  # the median run
        res["runs_total"] = [round(t, 2) for t in totals]
        res["runs_cpu"] = [round(r["cpu"], 2) for r in runs]
        res["median_total"] = statistics.median(totals)
        res["load_before"], res["load_after"] = list(load_before), list(os.getloadavg())
        results.append(res)
    if args.json:
        print(json.dumps(results, indent=2))
        return
    con = Console()
    for res in results:
        t = Table(title=f"biventricular pipeline, case {res['name']}: {res['input_triangles']} input triangles → "
                        f"{res['surface_triangles']} surface triangles, {res['tetrahedra']} tetrahedra",
                  title_justify="left")
        t.add_column("step")
        t.add_column("command")
        t.add_column("time (s)", justify="right")
        t.add_column("CPU (s)", justify="right")
        cpus = res.get("step_cpu", {})
        for sid, cmd, dt in res["steps"]:
            t.add_row(sid, cmd, f"{dt:.2f}", f"{cpus[sid]:.2f}" if sid in cpus else "")
        paper = sum(dt for _, cmd, dt in res["steps"] if cmd != "fibers")
        paper_cpu = sum(cpus.get(sid, 0.0) for sid, cmd, _ in res["steps"] if cmd != "fibers")
        t.add_row("", "(the steps before fibres: the paper's Section 3.2 ends with tetmesh)", f"{paper:.2f}",
                  f"{paper_cpu:.2f}" if cpus else "")
        t.add_row("total", "(incl. start-up and saving)", f"{res['total']:.2f}", f"{res['cpu']:.2f}", style="bold")
        con.print(t)
        target = 30.0 if res["name"] == "300k" else 600.0
        con.print(f"runs {res['runs_total']} s (CPU {res['runs_cpu']} s), median {res['median_total']:.2f} s; peak memory "
                  f"{res['peak_rss_mb']:.0f} MB; load average "
                  f"{' '.join(f'{x:.2f}' for x in res['load_before'])} → {' '.join(f'{x:.2f}' for x in res['load_after'])}")
        con.print(f"target: end to end ≤ {target:g} s on 2 cores: {res['median_total']:.2f} s "
                  f"({'met' if res['median_total'] <= target else 'NOT met'})")


if __name__ == "__main__":
    main()
