"""Time ``cardiomesh sample`` generators at ~10k, ~100k (and ~1M) triangles.

    .venv/bin/python benchmarks/bench_sample.py [--sizes 10k,100k] [--names lv-wall,shell]

The edge length for a target triangle count N is derived from the default mesh
(triangle count ∝ 1/h²).  Each row is one in-process call of the generator,
checks included (validation, self-intersection test, quality).  vmtk has no
equivalent command, so there is no vmtk column.
"""

from __future__ import annotations

import argparse
import time


def parse_count(text: str) -> int:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from benchlib import parse_size

    return parse_size(text)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="10k,100k", help="target triangle counts, e.g. 10k,100k,1M")
    ap.add_argument("--names", default="", help="comma-separated sample names (default: all)")
    a = ap.parse_args()
    from rich.console import Console
    from rich.table import Table

    from cardiomesh_cli import samples
    from cardiomesh_cli.kernels.quality import triangle_quality

    names = [n for n in a.names.split(",") if n] or list(samples.SAMPLES)
    targets = [parse_count(s) for s in a.sizes.split(",") if s]
    t = Table(title="cardiomesh sample: generation time (checks included)")
    for c in ("sample", "target", "size mm", "triangles", "seconds", "min quality"):
        t.add_column(c)
    for name in names:
        h0 = samples.SAMPLES[name].parameters()["size"]
        n0 = samples.generate(name).n_cells
        for n in targets:
            h = h0 * (n0 / n) ** 0.5
            start = time.perf_counter()
            s = samples.generate(name, size=h)
            dt = time.perf_counter() - start
            q = float(triangle_quality(s.points, s.triangles).min())
            t.add_row(name, f"{n:,}", f"{h:.3g}", f"{s.n_cells:,}", f"{dt:.2f}", f"{q:.3f}")
    Console().print(t)


if __name__ == "__main__":
    main()
