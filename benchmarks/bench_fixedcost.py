"""Fixed cost per command (issue 16): start-up + read + write of a ~100k-triangle VTP
with no algorithm (`convert`, `tag constant`), and `cardiomesh --help`.

    .venv/bin/python benchmarks/bench_fixedcost.py [--runs 7] [--size 0.8] [--breakdown] [--against DIR]

Each figure is the median of ``--runs`` whole processes (wall clock) and the median
CPU time (user + system) of the same runs: on a shared machine the CPU time is the
steadier of the two.  The load average is printed before and after.  Where the
time goes inside one process (``-X importtime``, cProfile) is printed with
``--breakdown``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]

TARGETS = {"help": 0.25, "convert": 0.35, "tag constant": 0.35}
#: packages a command with no algorithm should not need (pydantic: Typer's option coercion)
HEAVY = ("numpy", "pydantic", "rich", "meshio", "vtkmodules", "scipy")


def run_once(args, env=None):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"failed: {' '.join(map(str, args))}\n{r.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def measure(args, runs):
    walls, cpus = zip(*(run_once(args) for _ in range(runs)))
    return statistics.median(walls), statistics.median(cpus), min(walls)


def measure_against(args, runs, other_env):
    """(this code, the other code): runs alternate, so both see the same load."""
    ours, theirs = [], []
    for _ in range(runs):
        ours.append(run_once(args))
        theirs.append(run_once(args, other_env))
    return [(statistics.median(w), statistics.median(c), min(w)) for w, c in (zip(*ours), zip(*theirs))]


def breakdown(vtp: Path, out: Path):
    """Import times of the big packages and a cProfile of one convert, in-process."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "cardiomesh_cli", "convert", str(vtp),
                        str(out), "--force", "-q"], capture_output=True, text=True)
    rows = []
    for line in r.stderr.splitlines():
        if not line.startswith("import time:"):
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        if not cum_us.strip().isdigit():
            continue  # the column header
        name = name.rstrip()
        name = name.strip()
        if name in ("numpy", "typer", "rich", "pydantic", "vtkmodules", "meshio", "scipy", "cardiomesh_cli",
                    "cardiomesh_cli.cli", "cardiomesh_cli.io", "cardiomesh_cli.validate", "typer._adapters",
                    "vtkmodules.vtkCommonCore", "vtkmodules.vtkIOXML", "cardiomesh_plugins.convert"):
            rows.append((int(cum_us), name))
    print("largest imports in `convert` (cumulative, ms):")
    for us, name in sorted(rows, reverse=True)[:12]:
        print(f"  {us / 1000:7.1f}  {name}")
    print(f"heavy packages each command loads (of {', '.join(HEAVY)}):")
    for argv in (["--help"], ["sample", "--help"], ["convert", str(vtp), str(out), "--force", "-q"],
                 ["tag", "constant", str(vtp), "-o", str(out.with_name("const2.vtp")), "-q"]):
        code = ("import sys\nfrom cardiomesh_cli.cli import main\nrc = main(%r)\n"
                "print(' '.join(m for m in %r if m in sys.modules) or '-')" % (argv, HEAVY))
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        shown = " ".join(a if not a.endswith(".vtp") else Path(a).name for a in argv)
        print(f"  cardiomesh {shown:50s} {r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-200:]}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--size", type=float, default=0.8, help="biv-wall sample edge length (0.8: ~95k triangles)")
    ap.add_argument("--breakdown", action="store_true")
    ap.add_argument("--against", metavar="DIR", help="also run each command, alternately, with PYTHONPATH=DIR "
                    "(a checkout of the code before, with cardiomesh_plugins -> plugins beside cardiomesh_cli)")
    a = ap.parse_args()
    runs = max(5, a.runs)
    # an installed wheel has its bytecode compiled (pip does it); a source checkout run with
    # PYTHONDONTWRITEBYTECODE=1 would recompile ~0.15 s of modules in every process
    import compileall

    import cardiomesh_cli
    import cardiomesh_plugins

    for pkg in (cardiomesh_cli, cardiomesh_plugins):
        compileall.compile_dir(os.path.dirname(pkg.__file__), quiet=1)
    other_env = None
    if a.against:
        other_env = dict(os.environ, PYTHONPATH=str(Path(a.against).resolve()))
        for sub in ("cardiomesh_cli", "plugins"):
            compileall.compile_dir(str(Path(a.against) / sub), quiet=1)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        vtp = d / "biv.vtp"
        subprocess.run([*CARDIOMESH, "sample", "biv-wall", "--size", str(a.size), "-o", str(vtp), "-q"], check=True)
        from cardiomesh_cli.io import read_mesh

        n = read_mesh(vtp).n_cells
        load0 = os.getloadavg()
        rows = [
            ("help", "cardiomesh --help", [*CARDIOMESH, "--help"]),
            ("convert", f"cardiomesh convert IN.vtp OUT.vtp ({n} triangles)",
             [*CARDIOMESH, "convert", str(vtp), str(d / "out.vtp"), "--force", "-q"]),
            ("tag constant", f"cardiomesh tag constant IN.vtp -o OUT.vtp ({n} triangles)",
             [*CARDIOMESH, "tag", "constant", str(vtp), "-o", str(d / "const.vtp"), "-q"]),
            (None, "python -c pass (the interpreter alone)", [sys.executable, "-c", "pass"]),
            (None, "python -c 'import numpy'", [sys.executable, "-c", "import numpy"]),
        ]
        print(f"fixed cost per command: median of {runs} whole processes")
        print(f"{'command':60s} {'wall s':>7s} {'cpu s':>7s} {'min s':>7s} {'target':>7s}")
        for key, label, args in rows:
            if other_env is not None and key:
                (wall, cpu, mn), (w0, c0, m0) = measure_against(args, runs, other_env)
            else:
                wall, cpu, mn = measure(args, runs)
            target = f"≤{TARGETS[key]:.2f}" if key else ""
            verdict = "" if not key else ("  met" if min(wall, cpu) <= TARGETS[key] else "  NOT met")
            print(f"{label:60s} {wall:7.3f} {cpu:7.3f} {mn:7.3f} {target:>7s}{verdict}")
            if other_env is not None and key:
                print(f"{'  before (--against)':60s} {w0:7.3f} {c0:7.3f} {m0:7.3f}")
        load1 = os.getloadavg()
        print(f"load average (1, 5, 15 min): before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
              f"after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} on {os.cpu_count()} cores")
        if a.breakdown:
            breakdown(vtp, d / "out.vtp")


if __name__ == "__main__":
    main()
