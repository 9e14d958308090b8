"""Benchmark: large meshes and the size field (issue #16 "Large meshes" and "the
paper's scale in half a minute").

* ``info`` and ``check`` as whole processes (start-up, read, checks) of tetrahedral
  LV walls (``cardiomesh sample lv-tets``: ~100k, ~300k, ~800k and ~5M tetrahedra,
  ``--tets``) and of triangle LV walls (``cardiomesh sample lv-wall``: ~100k, ~300k
  and ~1M triangles, ``--triangles``): median of ``--repeat`` runs, peak resident
  memory of the process (ru_maxrss), its CPU time (user + system: the work, apart
  from the waiting on a shared machine), the time per element and the 1-minute
  load average when the size was measured; ``--baseline PYTHONPATH`` runs another
  checkout interleaved with this one, for a before/after table.  Targets: info and check of ~800k tetrahedra
  ≤ 3 s each; the time per element grows no faster than n log n from the smallest
  size to each larger one (ratio of µs/element ≤ log n₂ / log n₁); the memory at
  ~1M triangles and ~5M tetrahedra is printed.
* tetmesh with a size array against gmsh HXT with a constant size giving about the
  same number of tetrahedra (``conforming_tetmesh`` in a fresh process each run,
  ``--threads`` gmsh threads, ``--size-field`` auto/surface/background): target ≤ 1.5×
  per tetrahedron, by wall time and by CPU time (this process and its gmsh child: the
  steadier figure on a shared machine), with the worst tetrahedron of the runs (mean
  ratio and smallest dihedral angle).  The surface is a biv-wall (``--surface-size``;
  0.59 gives the paper-scale pipeline's ~175k triangles and ~1.2M tetrahedra) whose
  size array is its own vertex edge lengths (a surface remeshed to its size array, as
  in the pipelines).

The benchmark process itself imports no mesh code (a child's peak RSS counts its
parent's resident memory at the fork).  Inputs are generated once into ``--cache`` (default /tmp/cardiomesh-bench; the 5M-tet
mesh takes ~1.5 min and ~150 MB, the 1M-triangle surface ~30 s).  The children run
the ``cardiomesh_cli`` (and plugins) the interpreter imports, so the same script
measures another checkout through ``PYTHONPATH``.  The load average is printed
before and after (the machine is shared).

    .venv/bin/python benchmarks/bench_scale.py [--repeat 3] [--only info,tetmesh] [--cache DIR]
        [--tets 100k,300k,800k,5M] [--triangles 100k,300k,1M] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: lv-tets edge lengths (mm) and the tetrahedra they give (776k for 800k, 4.9M for 5M)
LV_TETS = {"100k": 0.62, "300k": 0.44, "800k": 0.315, "5M": 0.169}
#: lv-wall edge lengths (mm) and the triangles they give (~992k for 1M)
LV_WALL = {"100k": 0.283, "300k": 0.163, "1M": 0.0895}
TARGET_S = 3.0
TARGET_CASE = "800k"
SIZE_FIELD_RATIO = 1.5


def loadavg() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_process(cmd: list[str], pythonpath: str | None = None) -> tuple[float, float, float]:
    """(wall seconds, peak RSS in MB, CPU seconds) of one child process (``pythonpath``:
    its PYTHONPATH instead of this process's).  The CPU time (user + system) tells
    the work apart from the waiting on a loaded machine."""
    env = None if pythonpath is None else {**os.environ, "PYTHONPATH": pythonpath}
    t = time.perf_counter()
    # from a neutral folder: ``-m`` puts the working directory first on sys.path, and a
    # checkout's cardiomesh_cli there would shadow the one PYTHONPATH names
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                            cwd=tempfile.gettempdir())
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t
    err = proc.stderr.read().decode() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0,):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {err.strip()[-300:]}")
    return dt, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime


def sample_file(cache: Path, name: str, label: str) -> Path:
    """``cardiomesh sample NAME`` at the size of ``label``, generated once into the cache."""
    cache.mkdir(parents=True, exist_ok=True)
    volume = name == "lv-tets"
    size = (LV_TETS if volume else LV_WALL)[label]
    path = cache / f"{name.replace('-', '_')}_{label}.{'vtu' if volume else 'vtp'}"
    if not path.exists():
        print(f"generating {path.name} (sample {name} --size {size}) ...", file=sys.stderr, flush=True)
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", "sample", name, "--size", str(size),
                        "-o", str(path), "-q"], check=True)
    return path


def count_cells(path: Path) -> int:
    """The file's cell count, read in a child: this process stays small, because a
    child's ru_maxrss starts from its parent's resident size at the fork."""
    code = "import sys; from cardiomesh_cli.io import read_mesh; print(read_mesh(sys.argv[1]).n_cells)"
    out = subprocess.run([sys.executable, "-c", code, str(path)], check=True, capture_output=True, text=True,
                         cwd=tempfile.gettempdir()).stdout
    return int(out.split()[-1])


def lv_tets(cache: Path, label: str) -> Path:
    return sample_file(cache, "lv-tets", label)


def bench_info_check(cache: Path, repeat: int, tets=tuple(LV_TETS), triangles=tuple(LV_WALL),
                     baseline: str | None = None) -> list[dict]:
    """Rows per command and size.  With ``baseline`` (a PYTHONPATH, e.g. another
    checkout), each run is followed by the same run under it, and the rows carry its
    median and peak memory too (interleaved, so a change of load hits both alike)."""
    rows = []
    cases = [("lv-tets", "tetrahedra", t) for t in tets] + [("lv-wall", "triangles", t) for t in triangles]
    for name, element, label in cases:
        path = sample_file(cache, name, label)
        n = count_cells(path)
        for cmd in ("info", "check"):
            load = os.getloadavg()[0]
            argv = [sys.executable, "-m", "cardiomesh_cli", cmd, str(path)]
            runs, base = [], []
            for _ in range(repeat):
                runs.append(run_process(argv))
                if baseline is not None:
                    base.append(run_process(argv, baseline))
            med = statistics.median(r[0] for r in runs)
            extra = {} if baseline is None else {
                "baseline_median_s": statistics.median(r[0] for r in base),
                "baseline_runs_s": [round(r[0], 3) for r in base], "baseline_peak_rss_mb": max(r[1] for r in base),
                "baseline_cpu_s": statistics.median(r[2] for r in base)}
            rows.append({"command": cmd, "input": name, "case": label, "element": element, "elements": n,
                         **({"tetrahedra": n} if element == "tetrahedra" else {}),
                         "median_s": med, "us_per_element": 1e6 * med / n,
                         "cpu_s": statistics.median(r[2] for r in runs),
                         "runs_s": [round(r[0], 3) for r in runs], "peak_rss_mb": max(r[1] for r in runs),
                         "load_1min": round(max(load, os.getloadavg()[0]), 2), **extra})
    return rows


def growth(rows: list[dict]) -> list[dict]:
    """Per command and element kind: the µs/element of each size over the smallest
    size's, against the n log n bound log n / log n₀."""
    out = []
    for cmd in ("info", "check"):
        for element in ("tetrahedra", "triangles"):
            rs = sorted((r for r in rows if r["command"] == cmd and r["element"] == element), key=lambda r: r["elements"])
            for r in rs[1:]:
                ratio = r["us_per_element"] / rs[0]["us_per_element"]
                cpu_ratio = (r["cpu_s"] / r["elements"]) / (rs[0]["cpu_s"] / rs[0]["elements"])
                bound = math.log(r["elements"]) / math.log(rs[0]["elements"])
                out.append({"command": cmd, "element": element, "from": rs[0]["elements"], "to": r["elements"],
                            "ratio": ratio, "cpu_ratio": cpu_ratio, "bound": bound, "met": ratio <= bound})
    return out


def print_info_check(rows: list[dict]) -> None:
    print(f"\n{'command':8} {'input':8} {'case':5} {'elements':>9} {'median s':>9} {'cpu s':>6} {'µs/elem':>8} "
          f"{'peak MB':>8} {'load':>5}  runs")
    for r in rows:
        print(f"{r['command']:8} {r['input']:8} {r['case']:5} {r['elements']:9d} {r['median_s']:9.2f} {r['cpu_s']:6.2f} "
              f"{r['us_per_element']:8.2f} {r['peak_rss_mb']:8.0f} {r['load_1min']:5.2f}  {r['runs_s']}")
    if rows and "baseline_median_s" in rows[0]:
        print(f"\n{'command':8} {'input':8} {'case':5} {'baseline s':>10} {'this s':>7} {'speed-up':>8} "
              f"{'base cpu':>8} {'cpu':>5} {'baseline MB':>11} {'this MB':>8}")
        for r in rows:
            print(f"{r['command']:8} {r['input']:8} {r['case']:5} {r['baseline_median_s']:10.2f} {r['median_s']:7.2f} "
                  f"{r['baseline_median_s'] / r['median_s']:7.2f}x {r['baseline_cpu_s']:8.2f} {r['cpu_s']:5.2f} "
                  f"{r['baseline_peak_rss_mb']:11.0f} {r['peak_rss_mb']:8.0f}")
    for cmd in ("info", "check"):
        big = [r for r in rows if r["command"] == cmd and r["input"] == "lv-tets" and r["case"] == TARGET_CASE]
        if big:
            b = big[0]
            print(f"target: {cmd} of {b['elements']} tetrahedra ≤ {TARGET_S:g} s: {b['median_s']:.2f} s "
                  f"({'met' if b['median_s'] <= TARGET_S else 'NOT met'})")
    for g in growth(rows):
        one = {"tetrahedra": "tetrahedron", "triangles": "triangle"}[g["element"]]
        print(f"target: {g['command']} time per {one} from {g['from']} to {g['to']} grows ≤ n log n: "
              f"×{g['ratio']:.2f} (bound ×{g['bound']:.2f}, {'met' if g['met'] else 'NOT met'}; "
              f"CPU time per element ×{g['cpu_ratio']:.2f})")
    for cmd in ("info", "check"):
        for element in ("triangles", "tetrahedra"):
            rs = [r for r in rows if r["command"] == cmd and r["element"] == element]
            if rs:
                b = max(rs, key=lambda r: r["elements"])
                print(f"memory: {cmd} of {b['elements']} {element}: peak {b['peak_rss_mb']:.0f} MB "
                      f"({b['peak_rss_mb'] * 1e6 / b['elements']:.0f} B per element)")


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
    ap.add_argument("--tets", default=",".join(LV_TETS), help=f"lv-tets sizes for info/check (of {', '.join(LV_TETS)})")
    ap.add_argument("--triangles", default=",".join(LV_WALL),
                    help=f"lv-wall sizes for info/check (of {', '.join(LV_WALL)}; empty for none)")
    ap.add_argument("--baseline", metavar="PYTHONPATH", default=None,
                    help="also run info/check under this PYTHONPATH (e.g. another checkout), interleaved")
    ap.add_argument("--size-field", default="auto", choices=("auto", "surface", "background"),
                    help="conforming_tetmesh's size_field for the size-array runs")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    only = {x.strip() for x in args.only.split(",")}
    res: dict = {"load_before": loadavg()}
    if "info" in only:
        pick = lambda v, table: [x for x in (y.strip() for y in v.split(",")) if x and x in table]  # noqa: E731
        res["info_check"] = bench_info_check(Path(args.cache).resolve(), args.repeat, pick(args.tets, LV_TETS),
                                             pick(args.triangles, LV_WALL), args.baseline)
        res["growth"] = growth(res["info_check"])
    if "tetmesh" in only:
        res["tetmesh"] = bench_tetmesh(args.repeat, args.surface_size, args.threads, args.size_field, Path(args.cache))
    res["load_after"] = loadavg()
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"load average before: {res['load_before']}")
    if "info_check" in res:
        print_info_check(res["info_check"])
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
