"""Curvature kernels in process: the vectorised quadric fit (default) vs libigl vs discrete.

    .venv/bin/python benchmarks/bench_curvature.py [--sizes 10k,100k,1M] [--repeat 3] [--radius 5]

Timing table: ``curvature(points, triangles, "mean", method=...)`` (the whole function:
fit, invalid-vertex fill) for method = quadric (the new default), libigl
(``igl.principal_curvature``, same radius) and discrete (Meyer et al. one-ring), at
each size on two surfaces: the cap sphere of ``bench_size.make_cap_sphere`` (a UV
sphere, r = 10, with needle triangles at its poles) and a noisy irregular sphere
(icosphere whose vertices are jittered along the surface by 25 % of an edge and
radially by 2 %: irregular valences, angles and noise).  Medians of ``--repeat`` runs,
each after one warm-up call; the load average is printed with the table.

Accuracy table: max and median |κ − exact| of κ_max, κ_min and the mean on a sphere
(r = 10: κ = 0.1), the noisy sphere (against the sphere it was jittered from: the
noise shows how much each fit smooths) and on the ellipsoid x²/10² + y²/7² + z²/5² = 1 (principal
curvatures from the implicit equation), both icosphere-based (~20k and ~80k
triangles), plus the cap sphere at the smallest timed size.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_size import make_cap_sphere  # noqa: E402
from benchlib import parse_size  # noqa: E402

METHODS = ("quadric", "libigl", "discrete")


def icosphere_with(n_tris: int, radius: float = 10.0):
    """The icosphere with the subdivision level whose 20·4^k triangles are nearest n_tris."""
    import pyvista as pv

    k = int(round(np.log(max(n_tris, 20) / 20.0) / np.log(4.0)))
    s = pv.Icosphere(radius=radius, nsub=max(k, 1))
    return np.asarray(s.points, float), np.asarray(s.regular_faces, np.int64)


def noisy_sphere(n_tris: int, seed: int = 0):
    """Icosphere with tangential jitter (25 % of an edge) and radial noise (2 % of an edge)."""
    P, F = icosphere_with(n_tris)
    rng = np.random.default_rng(seed)
    h = np.linalg.norm(P[F] - P[np.roll(F, 1, axis=1)], axis=2).mean()
    P = P + rng.normal(0.0, 0.25 * h, P.shape)
    r = np.linalg.norm(P, axis=1, keepdims=True)
    P = P / r * (10.0 + rng.normal(0.0, 0.02 * h, (len(P), 1)))
    return P, F


def ellipsoid(abc=(10.0, 7.0, 5.0), n_tris: int = 80_000):
    P, F = icosphere_with(n_tris, 1.0)
    return P / np.linalg.norm(P, axis=1, keepdims=True) * np.asarray(abc), F


def ellipsoid_exact(P, abc=(10.0, 7.0, 5.0)):
    a2 = np.asarray(abc, float) ** 2
    g, d = 2.0 * P / a2, 2.0 / a2
    gn = np.linalg.norm(g, axis=1)
    H = (gn ** 2 * d.sum() - (g * g) @ d) / (2.0 * gn ** 3)
    K = (g * g) @ np.array([d[1] * d[2], d[0] * d[2], d[0] * d[1]]) / gn ** 4
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root


def time_method(P, F, method, radius, repeat):
    from cardiomesh_cli.algorithms.curvature import curvature

    curvature(P, F, "mean", method=method, radius=radius)          # warm-up (imports, caches)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        curvature(P, F, "mean", method=method, radius=radius)
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def accuracy(P, F, exact_max, exact_min, method, radius):
    from cardiomesh_cli.algorithms.curvature import curvature

    out = []
    for kind, ex in (("max", exact_max), ("min", exact_min), ("mean", 0.5 * (exact_max + exact_min))):
        e = np.abs(curvature(P, F, kind, method=method, radius=radius) - ex)
        out.append((float(e.max()), float(np.median(e))))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10k,100k,1M")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--radius", type=int, default=5)
    ap.add_argument("--methods", default=",".join(METHODS))
    args = ap.parse_args(argv)
    from rich.console import Console
    from rich.table import Table

    console = Console(width=150)
    sizes = [parse_size(s) for s in args.sizes.split(",") if s]
    methods = [m for m in args.methods.split(",") if m]

    t = Table(title=f"curvature(..., 'mean') in process, radius {args.radius}: median of {args.repeat} runs (s)")
    t.add_column("surface")
    t.add_column("triangles", justify="right")
    t.add_column("points", justify="right")
    for m in methods:
        t.add_column(m, justify="right")
    if "quadric" in methods and "libigl" in methods:
        t.add_column("libigl / quadric", justify="right")
    for size in sizes:
        cap = make_cap_sphere(size)
        for name, (P, F) in (("cap sphere", (np.asarray(cap.points, float), np.asarray(cap.triangles, np.int64))),
                             ("noisy sphere", noisy_sphere(size))):
            times = {m: time_method(P, F, m, args.radius, args.repeat) for m in methods}
            row = [name, f"{len(F):,}", f"{len(P):,}"] + [f"{times[m]:.3f}" for m in methods]
            if "quadric" in times and "libigl" in times:
                row.append(f"{times['libigl'] / times['quadric']:.1f}×")
            t.add_row(*row)
            console.print(f"  {name} {len(F):,} triangles: " + ", ".join(f"{m} {times[m]:.3f} s" for m in methods),
                          highlight=False)
    load = os.getloadavg()
    console.print(t)
    console.print(f"load average (1, 5, 15 min) after timing: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
                  f"{os.cpu_count()} CPUs")

    a = Table(title=f"accuracy, radius {args.radius}: max / median |κ − exact| (1/length)")
    a.add_column("surface")
    a.add_column("triangles", justify="right")
    a.add_column("method")
    for k in ("κ_max", "κ_min", "mean"):
        a.add_column(k, justify="right")
    Ps, Fs = icosphere_with(20_000)
    Pe, Fe = ellipsoid()
    cap = make_cap_sphere(min(sizes))
    Pc, Fc = np.asarray(cap.points, float), np.asarray(cap.triangles, np.int64)
    Pn, Fn = noisy_sphere(20_000)
    cases = [("sphere r=10", Ps, Fs, np.full(len(Ps), 0.1), np.full(len(Ps), 0.1)),
             ("noisy sphere r=10", Pn, Fn, np.full(len(Pn), 0.1), np.full(len(Pn), 0.1)),
             ("ellipsoid 10·7·5", Pe, Fe, *ellipsoid_exact(Pe)),
             ("cap sphere r=10", Pc, Fc, np.full(len(Pc), 0.1), np.full(len(Pc), 0.1))]
    for name, P, F, emax, emin in cases:
        for m in methods:
            errs = accuracy(P, F, emax, emin, m, args.radius)
            a.add_row(name, f"{len(F):,}", m, *[f"{mx:.2e} / {md:.2e}" for mx, md in errs])
    console.print(a)


if __name__ == "__main__":
    main()
