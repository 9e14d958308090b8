"""What the benchmark scripts share: size parsing and timing a command."""

from __future__ import annotations

import subprocess
import sys
import time

CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]


def parse_size(text: str) -> int:
    """'10k' -> 10000, '1M' -> 1000000, '2500' -> 2500."""
    t = text.strip().lower()
    mult = 1
    if t.endswith("k"):
        mult, t = 1_000, t[:-1]
    elif t.endswith("m"):
        mult, t = 1_000_000, t[:-1]
    return int(float(t) * mult)


def timed(cmd, timeout, env=None, cwd=None, width: int = 100):
    """(seconds, "") for a command that succeeded, else (None, its last error line)."""
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
    except subprocess.TimeoutExpired:
        return None, "timeout"
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        return None, (r.stderr.strip().splitlines() or ["failed"])[-1][:width]
    return dt, ""
