"""Start-up time of `cardiomesh --help` (median of N runs) and of one command's --help.

    .venv/bin/python benchmarks/bench_startup.py [--runs 15]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def median_time(args, runs):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cardiomesh_cli", *args], capture_output=True, check=True)
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    a = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"cardiomesh start-up (median of {a.runs} runs; target ≤ 0.25 s, issue 16; see also bench_fixedcost.py)")
    for c in ("command", "median s", "min s"):
        t.add_column(c)
    for args in (["--help"], ["info", "--help"], ["plugins", "--json"]):
        med, mn = median_time(args, a.runs)
        t.add_row("cardiomesh " + " ".join(args), f"{med:.3f}", f"{mn:.3f}")
    Console().print(t)


if __name__ == "__main__":
    main()
