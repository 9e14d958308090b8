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
* ``--only volume`` (opt-in: ~10 min at ``--tets 100k,800k,5M``): the other commands
  that take a tetrahedral mesh, as whole processes on the same lv-tets (``convert``
  VTU → VTU and → .msh, ``extract`` of a volume tag and of a surface tag, ``tethex
  --rbs 0``, ``fibers`` and ``coordinates`` with tags 5 BASE, 6 ENDO, 7 EPI, ``refine``
  to half the edge length (~×8 tetrahedra; only up to 400k tetrahedra), ``repair``,
  ``transform``), and the surface commands on the lv-wall (``--volume-triangles``,
  default 1M: ``convert``, ``extract``, ``repair``, ``thickness``): median wall time,
  CPU time, peak RSS, µs and bytes per element and the growth of the time per element
  from the smallest size against the n log n bound, as rich tables.  A failed run is a
  row with its one error line; a size is skipped with the reason when the smaller
  size's memory (× n) or time (× n log n) projects past ``--max-rss-gb`` or
  ``--timeout``, and a run past either is killed (its row says so); ``--commands`` picks commands by
  name prefix, ``--big-repeat`` the runs at more than 2M elements, ``--print FILE``
  re-prints a saved ``--json``.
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

    .venv/bin/python benchmarks/bench_scale.py [--repeat 3] [--only info,tetmesh,volume] [--cache DIR]
        [--tets 100k,300k,800k,5M] [--triangles 100k,300k,1M] [--json]
    .venv/bin/python benchmarks/bench_scale.py --only volume --tets 100k,800k,5M --volume-triangles 100k,1M \
        --big-repeat 1 [--commands fibers,tethex] [--max-rss-gb 8] [--timeout 900] [--print saved.json]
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
import threading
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
    dt, rss, cpu, code, err = try_process(cmd, pythonpath)
    if code != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({code}): {err.strip()[-300:]}")
    return dt, rss, cpu


def _rss_watch(pid: int, limit_mb: float, killed: list, stop: threading.Event) -> None:
    """Kill ``pid`` once its resident memory passes ``limit_mb`` (polled from /proc)."""
    while not stop.wait(0.25):
        try:
            with open(f"/proc/{pid}/status") as f:
                rss = next(int(x.split()[1]) for x in f if x.startswith("VmRSS:")) / 1024.0
        except (OSError, StopIteration):
            return
        if rss > limit_mb:
            killed.append(rss)
            os.kill(pid, 9)
            return


def try_process(cmd: list[str], pythonpath: str | None = None, timeout: float | None = None,
                max_rss_mb: float | None = None) -> tuple[float, float, float, int | str | None, str]:
    """run_process that does not stop on a failure: (wall s, peak RSS MB, CPU s, exit
    code, stderr); after ``timeout`` seconds the child is killed and the code is None;
    past ``max_rss_mb`` of resident memory it is killed and the code is "rss"."""
    env = None if pythonpath is None else {**os.environ, "PYTHONPATH": pythonpath}
    t = time.perf_counter()
    # from a neutral folder: ``-m`` puts the working directory first on sys.path, and a
    # checkout's cardiomesh_cli there would shadow the one PYTHONPATH names
    with tempfile.TemporaryFile() as errf:  # a file, not a pipe: a chatty child cannot block on it
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errf, env=env, cwd=tempfile.gettempdir())
        timer = None if timeout is None else threading.Timer(timeout, proc.kill)  # a blocking wait, timed exactly
        if timer is not None:
            timer.start()
        over: list = []
        stop = threading.Event()
        if max_rss_mb is not None:
            threading.Thread(target=_rss_watch, args=(proc.pid, max_rss_mb, over, stop), daemon=True).start()
        _, status, usage = os.wait4(proc.pid, 0)
        stop.set()
        dt = time.perf_counter() - t
        killed = timer is not None and not timer.is_alive() and dt >= timeout
        if timer is not None:
            timer.cancel()
        errf.seek(0)
        err = errf.read().decode(errors="replace")
    proc.returncode = os.waitstatus_to_exitcode(status)
    code = "rss" if over else None if killed else proc.returncode
    return dt, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime, code, err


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
    rows = [r for r in rows if r.get("median_s") is not None]  # failed, refused or skipped rows have no time
    for cmd in dict.fromkeys(r["command"] for r in rows):
        for element in ("tetrahedra", "triangles"):
            rs = sorted((r for r in rows if r["command"] == cmd and r["element"] == element), key=lambda r: r["elements"])
            for r in rs[1:]:
                ratio = r["us_per_element"] / rs[0]["us_per_element"]
                cpu_ratio = (r["cpu_s"] / r["elements"]) / (rs[0]["cpu_s"] / rs[0]["elements"])
                bound = math.log(r["elements"]) / math.log(rs[0]["elements"])
                out.append({"command": cmd, "element": element, "from": rs[0]["elements"], "to": r["elements"],
                            "ratio": ratio, "cpu_ratio": cpu_ratio, "bound": bound, "met": ratio <= bound,
                            "rss_ratio": (r["peak_rss_mb"] / r["elements"]) / (rs[0]["peak_rss_mb"] / rs[0]["elements"])})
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


#: the volume part: the commands that take a tetrahedral mesh, as ``(name, argv after
#: ``cardiomesh``)``; {i} is the input, {o} an output folder, {wall} the 100k lv-wall
#: (refine's distance surface), {h} half the lv-tets mean edge length (refine: ×8 tets)
VOLUME_COMMANDS = [
    ("convert vtu→vtu", ["convert", "{i}", "{o}/out.vtu"]),
    ("convert vtu→msh", ["convert", "{i}", "{o}/out.msh"]),
    ("extract --volume-tags 8", ["extract", "{i}", "-o", "{o}/out.vtp", "--volume-tags", "8"]),
    ("extract --tags 6", ["extract", "{i}", "-o", "{o}/out.vtp", "--tags", "6"]),
    ("tethex --rbs 0", ["tethex", "{i}", "-o", "{o}/out.vtu", "--rbs", "0"]),
    ("fibers", ["fibers", "{i}", "-o", "{o}/out.vtu", "--base", "5", "--endo", "6", "--epi", "7"]),
    ("coordinates", ["coordinates", "{i}", "-o", "{o}/out.vtu", "--base", "5", "--endo", "6", "--epi", "7"]),
    ("refine ×8", ["refine", "{i}", "-o", "{o}/out.vtu", "--alpha", "0.001", "--beta", "1", "--min", "{h}",
                   "--distance-to", "{wall}"]),
    ("repair", ["repair", "{i}", "-o", "{o}/out.vtu"]),
    ("transform", ["transform", "{i}", "-o", "{o}/out.vtu", "--rotate", "z:30", "--translate", "1,2,3"]),
]
#: the surface commands on the lv-wall (tags 5 BASE, 6 ENDO, 7 EPI)
SURFACE_COMMANDS = [
    ("convert vtp→vtp", ["convert", "{i}", "{o}/out.vtp"]),
    ("convert vtp→msh", ["convert", "{i}", "{o}/out.msh"]),
    ("extract --tags 6", ["extract", "{i}", "-o", "{o}/out.vtp", "--tags", "6"]),
    ("repair", ["repair", "{i}", "-o", "{o}/out.vtp"]),
    ("thickness", ["thickness", "{i}", "-o", "{o}/out.vtp", "--internal", "6", "--external", "7"]),
]
#: refine only below this many tetrahedra (it makes ~8× as many, through MMG3D: ~40 s at 100k)
REFINE_MAX_TETS = 400_000
#: lv-tets mean edge length over its --size (0.836 mm at --size 0.62)
LV_TETS_EDGE = 1.35


def _error_line(err: str) -> str:
    lines = [x.strip() for x in err.splitlines() if x.strip()]
    errs = [x for x in lines if x.startswith("error:")]
    return (errs or lines or ["(no message)"])[-1][:300]


def bench_commands(cache: Path, repeat: int, tets=tuple(LV_TETS), triangles=("1M",), commands: str = "",
                   timeout: float = 900.0, max_rss_gb: float = 8.0, big_repeat: int | None = None) -> list[dict]:
    """Rows per command and size for VOLUME_COMMANDS on lv-tets and SURFACE_COMMANDS
    on lv-wall, each a whole process (median of ``repeat`` runs; its outputs are
    written to a temporary folder and deleted).  A failed run gives a row with its
    error line and no time; a size is skipped (with the reason) when the smaller
    size's peak memory scaled by n, or its time scaled by n log n, projects past
    ``max_rss_gb`` or ``timeout``; a run past either is killed (the row says so).  ``commands``: comma-separated
    name prefixes to keep (empty: all); ``big_repeat``: runs for inputs of more than
    2M elements (default ``repeat``)."""
    keep = [c.strip() for c in commands.split(",") if c.strip()]
    wanted = lambda name: not keep or any(name.startswith(k) for k in keep)  # noqa: E731
    cases = [("lv-tets", "tetrahedra", t, VOLUME_COMMANDS) for t in tets] + \
            [("lv-wall", "triangles", t, SURFACE_COMMANDS) for t in triangles]
    wall = sample_file(cache, "lv-wall", "100k") if any(wanted(n) for n, _ in VOLUME_COMMANDS if n.startswith("refine")) \
        and tets else None
    rows: list[dict] = []
    for name, element, label, table in cases:
        path = sample_file(cache, name, label)
        n = count_cells(path)
        for cname, argv in table:
            if not wanted(cname):
                continue
            row = {"command": cname, "input": name, "case": label, "element": element, "elements": n,
                   "median_s": None, "cpu_s": None, "us_per_element": None, "peak_rss_mb": None, "runs_s": []}
            prev = [r for r in rows if r["command"] == cname and r["element"] == element and r["median_s"]]
            reason = None
            if cname.startswith("refine") and n > REFINE_MAX_TETS:
                reason = f"skipped: refine only up to {REFINE_MAX_TETS} tetrahedra (it multiplies them by ~8)"
            elif prev:
                p = max(prev, key=lambda r: r["elements"])
                scale = (n / p["elements"]) * (math.log(n) / math.log(p["elements"]))
                if p["peak_rss_mb"] * n / p["elements"] > 1024 * max_rss_gb:
                    reason = (f"skipped: {p['peak_rss_mb']:.0f} MB at {p['elements']} × n projects "
                              f"{p['peak_rss_mb'] * n / p['elements'] / 1024:.1f} GB > --max-rss-gb {max_rss_gb:g}")
                elif p["median_s"] * scale > timeout:
                    reason = (f"skipped: {p['median_s']:.1f} s at {p['elements']} × n log n projects "
                              f"{p['median_s'] * scale:.0f} s > --timeout {timeout:g}")
            if reason:
                print(f"{cname} at {n} {element}: {reason}", file=sys.stderr, flush=True)
                rows.append({**row, "error": reason, "load_1min": round(os.getloadavg()[0], 2)})
                continue
            load = os.getloadavg()[0]
            runs = []
            for _ in range(repeat if big_repeat is None or n <= 2_000_000 else big_repeat):
                with tempfile.TemporaryDirectory(dir=cache) as out:
                    cmd = [sys.executable, "-m", "cardiomesh_cli"] + [
                        a.format(i=path, o=out, wall=wall, h=f"{LV_TETS.get(label, 0) * LV_TETS_EDGE / 2:.4g}")
                        for a in argv] + ["-q"]
                    dt, rss, cpu, code, err = try_process(cmd, timeout=timeout, max_rss_mb=1024 * max_rss_gb)
                if code != 0:
                    line = (f"timed out after {timeout:g} s" if code is None else
                            f"killed past --max-rss-gb {max_rss_gb:g} after {dt:.0f} s (CPU {cpu:.0f} s)"
                            if code == "rss" else f"exit {code}: {_error_line(err)}")
                    print(f"{cname} at {n} {element}: {line}", file=sys.stderr, flush=True)
                    row.update(error=line, failed_after_s=round(dt, 2), peak_rss_mb=rss)
                    break
                runs.append((dt, rss, cpu))
            if runs and "error" not in row:
                med = statistics.median(r[0] for r in runs)
                row.update(median_s=med, cpu_s=statistics.median(r[2] for r in runs), us_per_element=1e6 * med / n,
                           peak_rss_mb=max(r[1] for r in runs), runs_s=[round(r[0], 3) for r in runs])
            row["load_1min"] = round(max(load, os.getloadavg()[0]), 2)
            rows.append(row)
    return rows


def print_commands(rows: list[dict], grow: list[dict]) -> None:
    """The rows of bench_commands as rich tables (one per element kind), with the growth
    of the time per element from the smallest size against the n log n bound."""
    from rich.console import Console  # only now: the children are measured from a small parent
    from rich.table import Table
    console = Console(width=None if sys.stdout.isatty() else 180)
    for element, title in (("tetrahedra", "commands on lv-tets"), ("triangles", "commands on lv-wall")):
        rs = [r for r in rows if r["element"] == element]
        if not rs:
            continue
        t = Table(title=f"{title} ({element}; whole processes, median wall time)")
        for col in ("command", "case", element, "median s", "CPU s", "peak MB", "µs/elem", "B/elem",
                    "growth × (CPU)", "bound ×", "load", "failed / skipped"):
            t.add_column(col, justify="left" if col in ("command", "case", "failed / skipped") else "right")
        for r in rs:
            g = next((g for g in grow if g["command"] == r["command"] and g["element"] == element
                      and g["to"] == r["elements"]), None)
            if r["median_s"] is None:
                mem = f"{r['peak_rss_mb']:.0f}" if r.get("peak_rss_mb") else ""
                t.add_row(r["command"], r["case"], str(r["elements"]), "", "", mem, "", "", "", "",
                          f"{r['load_1min']:.2f}", f"[red]{r['error']}[/red]")
                continue
            ok = "" if g is None else ("green" if g["met"] else "red")
            t.add_row(r["command"], r["case"], str(r["elements"]), f"{r['median_s']:.2f}", f"{r['cpu_s']:.2f}",
                      f"{r['peak_rss_mb']:.0f}", f"{r['us_per_element']:.2f}",
                      f"{r['peak_rss_mb'] * 1e6 / r['elements']:.0f}",
                      "" if g is None else f"[{ok}]{g['ratio']:.2f}[/{ok}] (CPU {g['cpu_ratio']:.2f})",
                      "" if g is None else f"{g['bound']:.2f}", f"{r['load_1min']:.2f}", "")
        console.print(t)
    over = [g for g in grow if not g["met"]]
    for g in over:
        print(f"NOT met: {g['command']} time per element from {g['from']} to {g['to']} {g['element']} "
              f"×{g['ratio']:.2f} > n log n bound ×{g['bound']:.2f} (CPU ×{g['cpu_ratio']:.2f}, "
              f"memory per element ×{g['rss_ratio']:.2f})")
    for g in grow:
        if g["rss_ratio"] > g["bound"]:
            print(f"memory: {g['command']} peak RSS per element from {g['from']} to {g['to']} {g['element']} "
                  f"×{g['rss_ratio']:.2f} > n log n bound ×{g['bound']:.2f}")
    for r in rows:
        if r["median_s"] is None:
            print(f"failed or skipped: {r['command']} at {r['elements']} {r['element']}: {r['error']}")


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
    ap.add_argument("--only", default="info,tetmesh", help="comma-separated: info (info and check), tetmesh, volume (the other commands on lv-tets "
                         "and on the lv-wall: opt-in, ~10 min at the default sizes without 5M)")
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
    ap.add_argument("--volume-triangles", default="1M",
                    help=f"lv-wall sizes for the surface commands of the volume part (of {', '.join(LV_WALL)})")
    ap.add_argument("--commands", default="",
                    help="volume part: comma-separated command-name prefixes to run (e.g. convert,tethex; default all)")
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="volume part: kill a run after this many seconds; skip a size projected (n log n) past it")
    ap.add_argument("--max-rss-gb", type=float, default=8.0,
                    help="volume part: skip a size whose peak memory, projected (× n) from the smaller size, "
                         "exceeds this (GB); kill a run whose resident memory passes it")
    ap.add_argument("--big-repeat", type=int, default=None,
                    help="volume part: runs per measurement for inputs of more than 2M elements (default --repeat)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--print", metavar="JSON", default=None,
                    help="measure nothing: print the tables of a saved --json output")
    args = ap.parse_args()
    only = {x.strip() for x in args.only.split(",")}
    if args.print:
        res = json.loads(Path(args.print).read_text())
        only = set()
    else:
        res = {"load_before": loadavg()}
    if "info" in only:
        pick = lambda v, table: [x for x in (y.strip() for y in v.split(",")) if x and x in table]  # noqa: E731
        res["info_check"] = bench_info_check(Path(args.cache).resolve(), args.repeat, pick(args.tets, LV_TETS),
                                             pick(args.triangles, LV_WALL), args.baseline)
        res["growth"] = growth(res["info_check"])
    if "volume" in only:
        pick = lambda v, table: [x for x in (y.strip() for y in v.split(",")) if x and x in table]  # noqa: E731
        res["commands"] = bench_commands(Path(args.cache).resolve(), args.repeat, pick(args.tets, LV_TETS),
                                         pick(args.volume_triangles, LV_WALL), args.commands, args.timeout,
                                         args.max_rss_gb, args.big_repeat)
        res["commands_growth"] = growth(res["commands"])
    if "tetmesh" in only:
        res["tetmesh"] = bench_tetmesh(args.repeat, args.surface_size, args.threads, args.size_field, Path(args.cache))
    res.setdefault("load_after", loadavg())
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"load average before: {res['load_before']}")
    if "info_check" in res:
        print_info_check(res["info_check"])
    if "commands" in res:
        print_commands(res["commands"], res["commands_growth"])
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
