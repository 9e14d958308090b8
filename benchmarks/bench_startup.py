"""Start-up time of `cardiomesh --help` (median of N runs, wall clock and CPU) and of
one command's --help.  On a shared machine the CPU time is the steadier figure.

    .venv/bin/python benchmarks/bench_startup.py [--runs 15]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time


def median_time(args, runs):
    times, cpus = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", *args], capture_output=True, check=True)
        times.append(time.perf_counter() - t)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(times), min(times), statistics.median(cpus)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    a = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"cardiomesh start-up (median of {a.runs} runs; target ≤ 0.25 s, issue 16; see also bench_fixedcost.py)")
    for c in ("command", "median s", "min s", "median CPU s"):
        t.add_column(c)
    load0 = os.getloadavg()[0]
    for args in (["--help"], ["info", "--help"], ["sample", "--help"], ["plugins", "--json"]):
        med, mn, cpu = median_time(args, a.runs)
        t.add_row("cardiomesh " + " ".join(args), f"{med:.3f}", f"{mn:.3f}", f"{cpu:.3f}")
    Console().print(t)
    print(f"load average (1 min): {load0:.2f} before, {os.getloadavg()[0]:.2f} after, on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
