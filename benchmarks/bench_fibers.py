"""Benchmark ``cardiomesh fibers`` against fenicsx-ldrb, both as whole processes.

    .venv/bin/python benchmarks/bench_fibers.py [--sizes 10k,100k] [--cases lv,biv] [--runs 3]

Inputs are generated (samples ``lv-tets`` and ``biv-tets`` at the edge length that gives
about N tetrahedra) and written as ``.vtu`` for cardiomesh and ``.msh`` for DOLFINx.
cardiomesh runs ``cardiomesh fibers IN.vtu -o OUT.vtu`` (read, Laplace solves, rules,
checks, write); fenicsx-ldrb runs ``benchmarks/ldrb_client.py`` (import, Gmsh read,
``dolfinx_ldrb``, save of the arrays) in the DOLFINx interpreter
(``$CARDIOMESH_DOLFINX_PYTHON``, else ``.venv-fenics/bin/python``; the column is
empty when it cannot import ldrb).  Same markers and angles (α 60/−60°, β −65/25°).
Reported: the median wall time over ``--runs``, fenicsx-ldrb's time inside its call,
the median angle between the two fibre fields (the sign of a fibre ignored), and the
1-minute load average before and after.

``--factor MESH.vtu --dirichlet 1,21,22`` times instead one Cholesky factorisation of
the P1 Laplacian of MESH (the vertices of those face tags fixed) in this process,
CHOLMOD's AMD ordering against the geometric nested dissection
(``cardiomesh_cli.kernels.ordering``), median of ``--runs``, with the nonzeros of the
factor and the largest difference of the two solutions.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from benchlib import CARDIOMESH, parse_size  # noqa: E402

WORK = Path(os.environ.get("CARDIOMESH_BENCH_DIR", "/tmp/cardiomesh_bench_fibers"))
ANGLES = {"alpha_endo": 60.0, "alpha_epi": -60.0, "beta_endo": -65.0, "beta_epi": 25.0}
CASES = {   # sample, default size, tets at the default size (measured), tags
    "lv": ("lv-tets", 1.5, 8853, {"base": 5, "lv": 6, "epi": 7}),
    "biv": ("biv-tets", 3.0, 13382, {"base": 2, "lv": 3, "rv": 4, "epi": 1}),
}


def fenics_python() -> str | None:
    for py in (os.environ.get("CARDIOMESH_DOLFINX_PYTHON"), str(ROOT / ".venv-fenics" / "bin" / "python")):
        if py and Path(py).exists():
            code = ("import sys, types\nimport dolfinx_solver\nfor n in ('adios2', 'adios4dolfinx'):\n"
                    "    try:\n        __import__(n)\n    except Exception:\n        sys.modules[n] = types.ModuleType(n)\n"
                    "import ldrb")
            if subprocess.run([py, "-c", code], capture_output=True).returncode == 0:
                return py
    return None


def make_input(case: str, n_tets: int) -> tuple[Path, Path, int]:
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    sample, h0, n0, _ = CASES[case]
    size = h0 * (n0 / n_tets) ** (1 / 3)
    vtu, msh = WORK / f"{case}-{n_tets}.vtu", WORK / f"{case}-{n_tets}.msh"
    if not vtu.exists():
        m = generate(sample, size=size)
        write_mesh(m, vtu)
        write_mesh(m, msh)
    from cardiomesh_cli.io import read_mesh

    return vtu, msh, read_mesh(vtu).n_cells


def run_timed(cmd, timeout=None):
    """(seconds, stdout); (None, "") when the command ran past ``timeout`` seconds."""
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, ""
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(" ".join(map(str, cmd)) + ": " + r.stderr[-500:])
    return dt, r.stdout


def factor_table(vtu: str, tags: list[int], runs: int) -> None:
    """One factorisation (and solve) with CHOLMOD's AMD vs the nested dissection."""
    from cvxopt import cholmod, matrix, spmatrix

    from cardiomesh_cli.algorithms.fibers import TetLaplace, face_nodes
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.ordering import geometric_nested_dissection

    m = read_mesh(vtu)
    lap = TetLaplace(m.points, m.cells)
    free = np.ones(lap.n, bool)
    free[face_nodes(m, tags)] = False
    u = np.flatnonzero(free)
    K = lap.K[u][:, u].tocoo()
    low = K.row >= K.col
    r, c = K.row[low].astype(np.int64), K.col[low].astype(np.int64)
    A = spmatrix(K.data[low], r, c, (len(u), len(u)))
    b = np.random.default_rng(0).standard_normal((len(u), 1))
    print(f"load average before: {os.getloadavg()[0]:.2f}; {m.n_cells} tetrahedra, {len(u)} unknowns")
    sols = {}
    for name in ("amd", "nested dissection"):
        times = []
        for _ in range(runs):
            t0 = time.perf_counter()
            if name == "amd":
                F = cholmod.symbolic(A, uplo="L")
            else:
                perm = geometric_nested_dissection(lap.points[u], r, c)
                F = cholmod.symbolic(A, p=matrix(perm.astype(int)), uplo="L")
            cholmod.numeric(A, F)
            times.append(time.perf_counter() - t0)
        B = matrix(b.copy())
        cholmod.solve(F, B)
        sols[name] = np.asarray(B)
        nnz = len(cholmod.getfactor(F))
        print(f"  {name}: ordering + symbolic + numeric {statistics.median(times):.2f} s "
              f"(runs {', '.join(f'{t:.2f}' for t in times)}), nnz(L) {nnz / 1e6:.1f}M", flush=True)
    print(f"  max |x_nd - x_amd| = {np.abs(sols['amd'] - sols['nested dissection']).max():.1e} "
          f"(max |x| {np.abs(sols['amd']).max():.1e})")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10k,100k")
    ap.add_argument("--cases", default="lv,biv")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-fenics", action="store_true", help="time cardiomesh only")
    ap.add_argument("--fenics-timeout", type=float, default=1800.0,
                    help="seconds after which a fenicsx-ldrb run is stopped and reported as '> T'")
    ap.add_argument("--factor", metavar="MESH.vtu", help="time one factorisation: AMD vs nested dissection")
    ap.add_argument("--dirichlet", default="1,21,22", help="with --factor: the face tags whose vertices are fixed")
    args = ap.parse_args()
    if args.factor:
        factor_table(args.factor, [int(t) for t in args.dirichlet.split(",")], args.runs)
        return
    WORK.mkdir(parents=True, exist_ok=True)
    py = None if args.no_fenics else fenics_python()
    from scipy.spatial import cKDTree

    from cardiomesh_cli.io import read_mesh

    print(f"load average before: {os.getloadavg()[0]:.2f}")
    rows = []
    for case in args.cases.split(","):
        tags = CASES[case][3]
        for label in args.sizes.split(","):
            vtu, msh, n = make_input(case, parse_size(label))
            out = WORK / f"{case}-{n}-fibres.vtu"
            cm = [*CARDIOMESH, "fibers", str(vtu), "-o", str(out), "--base", str(tags["base"]), "--endo",
                  str(tags["lv"]), "--epi", str(tags["epi"])] + (["--rv-endo", str(tags["rv"])] if "rv" in tags else [])
            cm += [f"--{k.replace('_', '-')}={v}" for k, v in ANGLES.items()] + ["--force"]
            t_cm = statistics.median(run_timed(cm)[0] for _ in range(args.runs))
            row = {"case": case, "tets": n, "cardiomesh_s": round(t_cm, 2)}
            print(f"  cardiomesh {case} {n} tets: {t_cm:.2f} s (load {os.getloadavg()[0]:.2f})", flush=True)
            if py:
                npz = WORK / f"{case}-{n}-ldrb.npz"
                fx = [py, str(ROOT / "benchmarks" / "ldrb_client.py"), str(msh), str(npz), json.dumps(tags),
                      json.dumps({f"{k}_lv": v for k, v in ANGLES.items()})]
                times, calls = [], []
                for _ in range(args.runs):
                    dt, so = run_timed(fx, args.fenics_timeout)
                    if dt is None:
                        break
                    times.append(dt)
                    calls.append(json.loads([ln for ln in so.splitlines() if ln.startswith("RESULT ")][-1][7:])["call_s"])
                if not times:
                    row.update(fenicsx_ldrb_s=f"> {args.fenics_timeout:.0f}")
                    rows.append(row)
                    print(json.dumps(row), flush=True)
                    continue
                d = np.load(npz)
                mine = read_mesh(out).point_data["fiber"]
                pts = read_mesh(vtu).points
                _, idx = cKDTree(d["x"]).query(pts)
                ang = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", d["f0"][idx], mine)), 0, 1)))
                row.update(fenicsx_ldrb_s=round(statistics.median(times), 2),
                           ldrb_call_s=round(statistics.median(calls), 2),
                           ratio=round(statistics.median(times) / t_cm, 1),
                           median_angle_deg=round(float(np.median(ang)), 2))
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r.get(k, "")) for k in keys) + " |")


if __name__ == "__main__":
    main()
