"""What the benchmark scripts share: size parsing, timing a command, the vmtk Python."""

from __future__ import annotations

import os
import subprocess
import sys
import time

CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]

#: the environment variable naming a Python with vmtk 1.5.2
VMTK_PYTHON_VAR = "CARDIOMESH_VMTK_PYTHON"


def vmtk_python() -> str | None:
    """``CARDIOMESH_VMTK_PYTHON`` as an absolute path (None when unset or empty).  A
    relative value (``.venv-vmtk/bin/python``) is taken from the directory the
    benchmark started in: the vmtk scripts run in scratch folders (vmtk's tagger
    writes files into its working directory), where a relative path names nothing.
    Not resolved through symlinks: a venv's python is a link, and the venv is found
    from the link's own path."""
    py = os.environ.get(VMTK_PYTHON_VAR, "").strip()
    return os.path.abspath(os.path.expanduser(py)) if py else None


# the scripts that read the variable themselves (and their children) see it absolute too
if vmtk_python():
    os.environ[VMTK_PYTHON_VAR] = vmtk_python()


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
    dt, err, _ = timed_peak(cmd, timeout, env, cwd, width)
    return dt, err


def timed_peak(cmd, timeout, env=None, cwd=None, width: int = 100):
    """(seconds, "", peak resident MB) for a command that succeeded, else (None, its
    last error line, peak MB or None).  The command runs under GNU time (``%M``: the
    largest resident set of the process and the children it waited for, gmsh's forked
    workers included); not through a fork of this process, whose own memory a child's
    ``ru_maxrss`` would start from.  Without /usr/bin/time the peak is None."""
    import os
    import re

    gnu_time = "/usr/bin/time"
    wrap = [gnu_time, "-f", "CARDIOMESH_PEAK_KB=%M"] if os.access(gnu_time, os.X_OK) else []
    t0 = time.perf_counter()
    try:
        r = subprocess.run(wrap + list(cmd), capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
    except subprocess.TimeoutExpired:
        return None, "timeout", None
    dt = time.perf_counter() - t0
    m = re.search(r"CARDIOMESH_PEAK_KB=(\d+)", r.stderr)
    peak = int(m.group(1)) / 1024.0 if m else None
    err_lines = [ln for ln in r.stderr.strip().splitlines() if "CARDIOMESH_PEAK_KB=" not in ln
                 and not ln.startswith("Command exited with non-zero status")]
    if r.returncode != 0:
        return None, (err_lines or ["failed"])[-1][:width], peak
    return dt, "", peak
