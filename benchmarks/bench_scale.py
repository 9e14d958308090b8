"""Benchmark: large meshes and the size field (issue #16 "Large meshes" and "the
paper's scale in half a minute").

* ``info`` and ``check`` of tetrahedral LV walls (``cardiomesh sample lv-tets``) of
  ~100k, ~300k and ~800k tetrahedra, each a whole process (start-up, read, checks),
  median of ``--repeat`` runs, peak resident memory of the process, and the time per
  tetrahedron from the smallest to the largest (growth no worse than n log n).
  Target: info and check of ~800k tetrahedra ≤ 3 s each.
* tetmesh with a size array against gmsh HXT with a constant size giving about the
  same number of tetrahedra (``conforming_tetmesh`` in a fresh process each run,
  ``--threads`` gmsh threads, ``--size-field`` auto/surface/background): target ≤ 1.5×
  per tetrahedron, by wall time and by CPU time (this process and its gmsh child: the
  steadier figure on a shared machine), with the worst tetrahedron of the runs (mean
  ratio and smallest dihedral angle).  The surface is a biv-wall (``--surface-size``;
  0.59 gives the paper-scale pipeline's ~175k triangles and ~1.2M tetrahedra) whose
  size array is its own vertex edge lengths (a surface remeshed to its size array, as
  in the pipelines).

Inputs are generated once into ``--cache`` (default /tmp/cardiomesh-bench).  The load
average is printed before and after (the machine is shared).

    .venv/bin/python benchmarks/bench_scale.py [--repeat 3] [--only info,tetmesh] [--cache DIR]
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

#: lv-tets edge lengths (mm) and the tetrahedra they give
LV_TETS = {"100k": 0.62, "300k": 0.44, "800k": 0.315}
TARGET_S = 3.0
SIZE_FIELD_RATIO = 1.5


def loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_process(cmd: list[str]) -> tuple[float, float]:
    """(wall seconds, peak RSS in MB) of one child process."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0,):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {err.strip()[-300:]}")
    return dt, usage.ru_maxrss / 1024.0


def lv_tets(cache: Path, label: str) -> Path:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"lv_tets_{label}.vtu"
    if not path.exists():
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", "sample", "lv-tets", "--size", str(LV_TETS[label]),
                        "-o", str(path), "-q"], check=True)
    return path


def bench_info_check(cache: Path, repeat: int) -> list[dict]:
    from cardiomesh_cli.io import read_mesh

    rows = []
    for label in LV_TETS:
        path = lv_tets(cache, label)
        n = read_mesh(path).n_cells
        for cmd in ("info", "check"):
            runs = [run_process([sys.executable, "-m", "cardiomesh_cli", cmd, str(path)]) for _ in range(repeat)]
            rows.append({"command": cmd, "case": label, "tetrahedra": n,
                         "median_s": statistics.median(r[0] for r in runs),
                         "runs_s": [round(r[0], 3) for r in runs], "peak_rss_mb": max(r[1] for r in runs)})
    return rows


TETMESH_CHILD = r"""
import json, sys, time
import numpy as np
from cardiomesh_cli.io import read_mesh
from cardiomesh_cli.algorithms.tetrahedral_meshing import conforming_tetmesh
s = read_mesh(sys.argv[1])
t = s.triangles
a, b = t.ravel(), t[:, [1, 2, 0]].ravel()
L = np.linalg.norm(s.points[a] - s.points[b], axis=1)
n = s.n_points
h = (np.bincount(a, L, n) + np.bincount(b, L, n)) / (np.bincount(a, minlength=n) + np.bincount(b, minlength=n))
mode = sys.argv[2]
import resource
def cpu():  # this process and its finished children (gmsh runs in a forked child)
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))
c0, t0 = cpu(), time.perf_counter()
if mode == "constant":
    m = conforming_tetmesh(s, size=float(sys.argv[3]), threads=int(sys.argv[4]))
else:
    m = conforming_tetmesh(s, size_values=h, threads=int(sys.argv[4]), size_field=mode)
dt, dc = time.perf_counter() - t0, cpu() - c0
from cardiomesh_cli.kernels.quality import tet_quality
P = m.points[m.cells]                                  # the smallest dihedral angle of each tetrahedron
fn = np.stack([np.cross(P[:, b] - P[:, a], P[:, c] - P[:, a]) for a, b, c in ((1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1))], 1)
fn /= np.linalg.norm(fn, axis=2, keepdims=True)
cos = np.stack([np.einsum("ij,ij->i", fn[:, i], fn[:, j]) for i in range(4) for j in range(i + 1, 4)], 1)
dihedral = np.degrees(np.pi - np.arccos(np.clip(cos, -1, 1))).min()
print(json.dumps({"s": dt, "cpu_s": dc, "tets": m.n_cells, "triangles": s.n_cells, "mean_h": float(h.mean()),
                  "q_min": float(tet_quality(m.points, m.cells).min()), "dihedral_min": float(dihedral)}))
"""


def tetmesh_once(surface: Path, mode: str, constant: float = 0.0, threads: int = 1) -> dict:
    out = subprocess.run([sys.executable, "-c", TETMESH_CHILD, str(surface), mode, str(constant), str(threads)],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def biv_wall(cache: Path, size: float) -> Path:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"biv_wall_{size:g}.vtp"
    if not path.exists():
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", "sample", "biv-wall", "--size", f"{size:g}",
                        "-o", str(path), "-q"], check=True)
    return path


def bench_tetmesh(repeat: int, surface_size: float, threads: int, size_field: str = "auto",
                  cache: Path = Path(tempfile.gettempdir()) / "cardiomesh-bench") -> list[dict]:
    rows = []
    surface = biv_wall(cache, surface_size)  # generated once, read by each run
    first = tetmesh_once(surface, size_field, threads=threads)
    mean_h = first["mean_h"]
    # the constant size that gives the same number of tetrahedra: calibrate once by h³
    probe = tetmesh_once(surface, "constant", mean_h, threads)
    const_h = mean_h * (probe["tets"] / first["tets"]) ** (1 / 3)
    field, const = [], []
    for _ in range(repeat):  # interleaved, so a change of load hits both alike
        field.append(tetmesh_once(surface, size_field, threads=threads))
        const.append(tetmesh_once(surface, "constant", const_h, threads))
    for name, runs in ((f"size array ({size_field})", field), (f"constant {const_h:.3g} mm", const)):
        rows.append({"case": name, "triangles": runs[0]["triangles"], "tetrahedra": runs[0]["tets"],
                     "median_s": statistics.median(r["s"] for r in runs), "runs_s": [round(r["s"], 2) for r in runs],
                     "median_cpu_s": statistics.median(r["cpu_s"] for r in runs),
                     "q_min": min(r["q_min"] for r in runs), "dihedral_min": min(r["dihedral_min"] for r in runs)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (the median is reported)")
    ap.add_argument("--only", default="info,tetmesh", help="comma-separated: info (info and check), tetmesh")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "cardiomesh-bench"),
                    help="folder for generated inputs (kept between runs)")
    ap.add_argument("--surface-size", type=float, default=1.0,
                    help="biv-wall edge length for the tetmesh case (mm; 1.0 gives ~60k triangles, ~270k tets)")
    ap.add_argument("--threads", type=int, default=1, help="gmsh threads for the tetmesh case")
    ap.add_argument("--size-field", default="auto", choices=("auto", "surface", "background"),
                    help="conforming_tetmesh's size_field for the size-array runs")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    only = {x.strip() for x in args.only.split(",")}
    res: dict = {"load_before": loadavg()}
    if "info" in only:
        res["info_check"] = bench_info_check(Path(args.cache), args.repeat)
    if "tetmesh" in only:
        res["tetmesh"] = bench_tetmesh(args.repeat, args.surface_size, args.threads, args.size_field, Path(args.cache))
    res["load_after"] = loadavg()
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"load average before: {res['load_before']}")
    if "info_check" in res:
        rows = res["info_check"]
        print(f"\n{'command':8} {'case':6} {'tets':>8} {'median s':>9} {'µs/tet':>7} {'peak MB':>8}  runs")
        for r in rows:
            print(f"{r['command']:8} {r['case']:6} {r['tetrahedra']:8d} {r['median_s']:9.2f} "
                  f"{1e6 * r['median_s'] / r['tetrahedra']:7.2f} {r['peak_rss_mb']:8.0f}  {r['runs_s']}")
        for cmd in ("info", "check"):
            big = [r for r in rows if r["command"] == cmd][-1]
            print(f"target: {cmd} of {big['tetrahedra']} tetrahedra ≤ {TARGET_S:g} s: {big['median_s']:.2f} s "
                  f"({'met' if big['median_s'] <= TARGET_S else 'NOT met'})")
    if "tetmesh" in res:
        rows = res["tetmesh"]
        print(f"\n{'tetmesh':24} {'triangles':>9} {'tets':>8} {'median s':>9} {'cpu s':>6} {'min q':>6} {'min dih':>7}  runs")
        for r in rows:
            print(f"{r['case']:24} {r['triangles']:9d} {r['tetrahedra']:8d} {r['median_s']:9.2f} {r['median_cpu_s']:6.2f} "
                  f"{r['q_min']:6.3f} {r['dihedral_min']:6.1f}°  {r['runs_s']}")
        a, b = rows
        ratio = (a["median_s"] / a["tetrahedra"]) / (b["median_s"] / b["tetrahedra"])
        cpu_ratio = (a["median_cpu_s"] / a["tetrahedra"]) / (b["median_cpu_s"] / b["tetrahedra"])
        print(f"target: size field within {SIZE_FIELD_RATIO:g}x of a constant size per tetrahedron: {ratio:.2f}x "
              f"({'met' if ratio <= SIZE_FIELD_RATIO else 'NOT met'}; CPU time {cpu_ratio:.2f}x, "
              "the steadier figure on a loaded machine)")
    print(f"load average after: {res['load_after']}")


if __name__ == "__main__":
    main()
