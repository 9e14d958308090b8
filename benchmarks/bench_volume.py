"""Benchmark the volume-mesh commands: tetmesh, tethex, refine, connect meshes.

    .venv/bin/python benchmarks/bench_volume.py [--sizes 10k,100k,1M] [--only tetmesh,tethex,refine,connect]

Inputs are generated: the idealised LV wall (``cardiomesh_cli.samples.lv_wall``)
meshed at the edge length that gives about N tetrahedra.  Every measurement runs
in its own subprocess, so the peak memory (ru_maxrss) is that of the step alone.

* tetmesh: ``cardiomesh_cli.volume.tetmesh`` (conforming engine: input checks,
  gmsh, conversion, surface-kept check) against the same gmsh calls made
  directly (the "mesher alone" time); target ratio ≤ 1.2.
* tethex: the kernel at RBS 0 (≈ N tets → 4N hexes) and RBS 2 on the small
  inputs, plus the whole CLI (read, split, checks, write).  With
  ``CARDIOMESH_VMTK_PYTHON`` set, ``vmtkmeshtethex`` runs on the same file and
  the ratio is vmtk's time over the whole cardiomesh command.
* refine: ``refine`` with f = distance to a point in the wall.
* connect: two stacked chambers connected at their annuli.

vmtk's ``vmtkmeshgenerator``, ``vmtkmeshconnector`` and ``vmtkmeshrefinement``
cannot run from the PyPI wheel (no TetGen): they are reported as such.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = Path(os.environ.get("CARDIOMESH_BENCH_DIR", "/tmp/cardiomesh_bench_volume"))
SIZES = {"10k": 10_000, "100k": 100_000, "1M": 1_000_000}
LV_WALL_VOLUME = 6031.0  # mm³ of the default lv-wall sample


def edge_for(n_tets: int) -> float:
    # a regular tetrahedron of edge h has volume h³/(6√2); gmsh's tets are ~2× that
    # here (measured: the factor 1.6 gave 82k tets for 100k and 760k for 1M)
    return (LV_WALL_VOLUME * 6 * 2 ** 0.5 / (2.0 * n_tets)) ** (1 / 3)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


# ----------------------------------------------------------------- inputs


def surface_file(label: str) -> Path:
    from cardiomesh_cli import samples
    from cardiomesh_cli.io import write_mesh

    path = WORK / f"lv_wall_{label}.vtp"
    if not path.exists():
        s = samples.lv_wall(size=edge_for(SIZES[label]))
        write_mesh(s, path)
    return path


def tets_file(label: str) -> Path:
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    path = WORK / f"lv_tets_{label}.vtu"
    if not path.exists():
        s = read_mesh(surface_file(label))
        m, _, _ = tetmesh(s, size=edge_for(SIZES[label]), engine="conforming", volume_tag=8, threads=1)
        write_mesh(m, path)
    return path


# ----------------------------------------------------------------- workers (one per subprocess)


def work_tetmesh_direct(label: str) -> dict:
    """The gmsh calls alone (what calling the mesher directly costs)."""
    import gmsh
    import numpy as np

    from cardiomesh_cli.io import read_mesh

    s = read_mesh(surface_file(label))
    h = edge_for(SIZES[label])
    base = peak_mb()
    t0 = time.perf_counter()
    gmsh.initialize(["-noenv"], readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("direct")
    surfs = []
    for i, t in enumerate(np.unique(s.tags)):
        e = gmsh.model.addDiscreteEntity(2, i + 1)
        if i == 0:
            gmsh.model.mesh.addNodes(2, e, np.arange(1, s.n_points + 1), s.points.ravel())
        gmsh.model.mesh.addElementsByType(e, 2, [], (s.triangles[s.tags == t] + 1).ravel())
        surfs.append(e)
    gmsh.model.geo.addVolume([gmsh.model.geo.addSurfaceLoop(surfs)])
    gmsh.model.geo.synchronize()
    f = gmsh.model.mesh.field.add("MathEval")
    gmsh.model.mesh.field.setString(f, "F", repr(h))
    gmsh.model.mesh.field.setAsBackgroundMesh(f)
    for k, v in {"Mesh.MeshSizeExtendFromBoundary": 0, "Mesh.MeshSizeFromPoints": 0,
                 "Mesh.MeshSizeFromCurvature": 0, "Mesh.MeshSizeMax": h, "General.NumThreads": 1,
                 "Mesh.Algorithm3D": 10, "Mesh.Optimize": 1}.items():
        gmsh.option.setNumber(k, v)
    gmsh.model.mesh.generate(3)
    _, en = gmsh.model.mesh.getElementsByType(4)
    gmsh.model.mesh.getNodes()
    n = len(en) // 4
    gmsh.finalize()
    return {"seconds": time.perf_counter() - t0, "tets": n, "triangles": s.n_cells, "peak_mb": peak_mb(), "base_mb": base}


def _time_tetmesh(label: str, engine: str, threads: int) -> dict:
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    s = read_mesh(surface_file(label))
    base = peak_mb()
    t0 = time.perf_counter()
    m, _, _ = tetmesh(s, size=edge_for(SIZES[label]), engine=engine, volume_tag=8, threads=threads)
    return {"seconds": time.perf_counter() - t0, "tets": m.n_cells, "triangles": s.n_cells,
            "peak_mb": peak_mb(), "base_mb": base}


def work_tetmesh(label: str) -> dict:
    # libraries imported before the clock starts, as gmsh is in work_tetmesh_direct
    import gmsh  # noqa: F401
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.spatial  # noqa: F401

    return _time_tetmesh(label, "conforming", 1)


def work_tetmesh_tetwild(label: str) -> dict:
    return _time_tetmesh(label, "tetwild", 2)


def work_tethex(label: str, rbs: int = 0) -> dict:
    import numpy as np

    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.quality import hex_scaled_jacobian
    from cardiomesh_cli.validate import hex_mesh_problems
    from cardiomesh_cli.algorithms.tet_hex import tethex

    m = read_mesh(tets_file(label))
    base = peak_mb()
    t0 = time.perf_counter()
    h = tethex(m, rbs)  # one pass from the template, its own checks included
    dt = time.perf_counter() - t0
    peak = peak_mb()
    t1 = time.perf_counter()
    # the generic checks on top, up to 4M hexahedra (the CLI skips them above 1M:
    # split() has checked the result against its template)
    if h.n_cells <= 4_000_000:
        sj = hex_scaled_jacobian(h.points, h.cells)
        probs = hex_mesh_problems(h)
    else:  # not run: reported as NaN / None, never as a made-up result
        sj, probs = np.array([np.nan]), None
    return {"seconds": dt, "check_seconds": time.perf_counter() - t1, "tets": m.n_cells, "hexes": h.n_cells,
            "quads": h.n_faces, "min_sj": float(sj.min()), "problems": probs, "peak_mb": peak, "base_mb": base}


def work_refine(label: str) -> dict:
    import numpy as np

    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.algorithms.mesh_refinement import refine_mesh

    m = read_mesh(tets_file(label))
    h = edge_for(SIZES[label])
    f = np.linalg.norm(m.points - np.array([9.0, 10.0, 0.0]), axis=1)
    base = peak_mb()
    t0 = time.perf_counter()
    out, rep = refine_mesh(m, f, alpha=0.25, beta=1.0, minimum=h / 3)
    return {"seconds": time.perf_counter() - t0, "tets": m.n_cells, "tets_out": out.n_cells,
            "refined": rep["tetrahedra_to_refine"], "peak_mb": peak_mb(), "base_mb": base}


def stacked_chambers(size: float):
    """An LV wall (base annulus tag 5 at x = -6) and its mirror image 3 mm below it."""
    import numpy as np

    from cardiomesh_cli import samples
    from cardiomesh_cli.mesh import VolumeMesh
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    w = samples.lv_wall(size=size)
    m1, _, _ = tetmesh(w, size=size, volume_tag=8)
    p = m1.points.copy()
    p[:, 0] = -12.0 - 3.0 - p[:, 0]
    m2 = VolumeMesh(p, m1.cells[:, [0, 2, 1, 3]], "tetra", np.full(m1.n_cells, 9, np.int32),
                    m1.faces[:, ::-1], m1.face_tags + 10)
    return m1, m2


def work_connect(label: str) -> dict:
    from cardiomesh_cli.algorithms.mesh_connection import connect_meshes

    # two chambers of N/2 tetrahedra each
    h = edge_for(SIZES[label] // 2)
    m1, m2 = stacked_chambers(h)
    base = peak_mb()
    t0 = time.perf_counter()
    out, rep = connect_meshes(m1, m2, [5], [15], size=h)
    return {"seconds": time.perf_counter() - t0, "tets": m1.n_cells + m2.n_cells, "tets_out": out.n_cells,
            "connection_tets": rep["connection_tets"], "peak_mb": peak_mb(), "base_mb": base}


def work_prepare(label: str) -> dict:
    surface_file(label)
    tets_file(label)
    return {}


WORKERS = {"prepare": work_prepare, "tetmesh": work_tetmesh, "tetmesh_direct": work_tetmesh_direct, "tetmesh_tetwild": work_tetmesh_tetwild,
           "tethex": work_tethex, "refine": work_refine, "connect": work_connect}


def run_worker(name: str, label: str, *extra, timeout: float = 1800) -> dict:
    cmd = [sys.executable, __file__, "--worker", name, label, *map(str, extra)]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout {timeout:.0f} s"}
    lines = [l for l in r.stdout.splitlines() if l.startswith("{")]
    if r.returncode != 0 or not lines:
        tail = (r.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": tail[:120]}
    return json.loads(lines[-1])


def run_cli(args: list[str], timeout: float = 1800) -> dict:
    exe = ROOT / ".venv" / "bin" / "cardiomesh"
    t0 = time.perf_counter()
    r = subprocess.run(["/usr/bin/time", "-f", "%M", str(exe), "-q", *args], capture_output=True, text=True, timeout=timeout)
    dt = time.perf_counter() - t0
    try:
        rss = int(r.stderr.strip().splitlines()[-1]) / 1024.0
    except (ValueError, IndexError):
        rss = float("nan")
    return {"seconds": dt, "rc": r.returncode, "peak_mb": rss}


def run_vmtk(script: str, args: list[str], timeout: float) -> dict:
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from benchlib import vmtk_python  # a relative path too (the scripts run in scratch folders)

    py = vmtk_python()
    if not py:
        return {"error": "CARDIOMESH_VMTK_PYTHON not set"}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([py, "-m", f"vmtk.{script}", *args], capture_output=True, text=True, timeout=timeout,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout {timeout:.0f} s"}
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        return {"error": (r.stderr.strip().splitlines() or ["failed"])[-1][:100], "seconds": dt}
    return {"seconds": dt}


def vmtk_hex_count(path: Path) -> int | None:
    try:
        import meshio

        m = meshio.read(str(path))
        return int(sum(len(b.data) for b in m.cells if b.type == "hexahedron"))
    except Exception:
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10k,100k,1M", help="comma-separated: 10k, 100k, 1M (tetrahedra)")
    ap.add_argument("--only", default="tetmesh,tethex,refine,connect", help="which commands")
    ap.add_argument("--vmtk-timeout", type=float, default=600.0, help="seconds per vmtk run")
    ap.add_argument("--tetwild", action="store_true", help="also time the tetwild engine (slow)")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        name, label, *extra = a.worker
        WORK.mkdir(parents=True, exist_ok=True)
        c0 = cpu_s()
        res = WORKERS[name](label, *map(int, extra))
        res["cpu_total"] = cpu_s() - c0
        print(json.dumps(res))
        return

    from rich.console import Console
    from rich.table import Table

    WORK.mkdir(parents=True, exist_ok=True)
    labels = [s.strip() for s in a.sizes.split(",") if s.strip()]
    only = set(a.only.split(","))
    rows = []
    con = Console(stderr=True)
    for label in labels:
        con.print(f"[dim]preparing inputs {label} …[/dim]")
        prep = run_worker("prepare", label)
        if "error" in prep:
            con.print(f"[red]could not prepare {label}: {prep['error']}[/red]")
            continue
        tets_file_path = WORK / f"lv_tets_{label}.vtu"
        if "tetmesh" in only:
            d = run_worker("tetmesh_direct", label)
            c = run_worker("tetmesh", label)
            ratio = c.get("seconds", float("nan")) / d.get("seconds", float("nan")) if "seconds" in d and "seconds" in c else float("nan")
            rows.append(("tetmesh conforming", label, f"{c.get('triangles', '?')} tri → {c.get('tets', '?')} tets",
                         c, f"gmsh direct {d.get('seconds', float('nan')):.2f} s; ratio {ratio:.2f}"))
            if a.tetwild:
                w = run_worker("tetmesh_tetwild", label, timeout=3600)
                rows.append(("tetmesh tetwild", label, f"→ {w.get('tets', '?')} tets", w, ""))
            rows.append(("vmtkmeshgenerator", label, "", {"error": "cannot run: the PyPI wheel has no TetGen"}, ""))
        if "tethex" in only:
            for rbs in (0, 2):
                if rbs == 2 and label not in ("10k", "100k"):
                    continue  # 1M tets with RBS 2 would be 256M hexahedra
                r = run_worker("tethex", label, rbs)
                rows.append((f"tethex RBS {rbs} (kernel)", label, f"{r.get('tets', '?')} tets → {r.get('hexes', '?')} hexes",
                             r, f"min SJ {r.get('min_sj', float('nan')):.3f}; generic checks "
                             + (f"{r.get('check_seconds', float('nan')):.1f} s, problems: {r['problems'] or 'none'}"
                                if r.get("problems") is not None else
                                "not run above 4M hexahedra" if "problems" in r else r.get("error", "failed"))))
                cli_out = WORK / (f"hex_{label}.vtu" if rbs == 0 else f"hex_rbs{rbs}_{label}.vtu")
                cli_out.unlink(missing_ok=True)
                c = run_cli(["tethex", str(tets_file_path), "--rbs", str(rbs), "-o", str(cli_out)])
                vm = ""
                if label in ("10k", "100k"):
                    out = WORK / (f"vmtk_hex_{label}.vtu" if rbs == 0 else f"vmtk_hex_rbs{rbs}_{label}.vtu")
                    v = run_vmtk("vmtkmeshtethex", ["-ifile", str(tets_file_path), "-ofile", str(out),
                                                    "-entityidsarray", "CellEntityIds", "-refinebysplitting", str(rbs)],
                                 a.vmtk_timeout)
                    if "seconds" in v and "error" not in v:
                        vm = (f"; vmtkmeshtethex {v['seconds']:.1f} s ({vmtk_hex_count(out)} hexes): "
                              f"ratio {v['seconds'] / c['seconds']:.1f}×")
                    else:
                        vm = f"; vmtk: {v.get('error')}"
                rows.append((f"tethex RBS {rbs} (CLI: read+split+check+write)", label, "", c, f"rc {c.get('rc')}{vm}"))
        if "refine" in only:
            r = run_worker("refine", label)
            rows.append(("refine (MMG3D)", label, f"{r.get('tets', '?')} → {r.get('tets_out', '?')} tets "
                         f"({r.get('refined', '?')} refined)", r, ""))
            rows.append(("vmtkmeshrefinement", label, "", {"error": "cannot run: the PyPI wheel has no TetGen"}, ""))
        if "connect" in only:
            r = run_worker("connect", label)
            rows.append(("connect meshes", label, f"{r.get('tets', '?')} → {r.get('tets_out', '?')} tets", r,
                         f"{r.get('connection_tets', '?')} connecting tets"))
            rows.append(("vmtkmeshconnector", label, "", {"error": "cannot run: the PyPI wheel has no TetGen"}, ""))

    t = Table(title="cardiomesh volume commands (2 cores)")
    for col in ("command", "size", "elements", "wall s", "CPU s (process)", "peak MB", "notes"):
        t.add_column(col)
    for name, label, elems, r, note in rows:
        if "error" in r:
            t.add_row(name, label, elems, "—", "—", "—", r["error"])
        else:
            cpu = r.get("cpu_total")
            t.add_row(name, label, elems, f"{r['seconds']:.2f}", "" if cpu is None else f"{cpu:.1f}",
                      f"{r.get('peak_mb', float('nan')):.0f}", note)
    import os

    Console(width=200).print(f"load average during the run: {os.getloadavg()[0]:.1f} (2 cores; wall times include waiting for CPU)")
    Console(width=200).print(t)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
