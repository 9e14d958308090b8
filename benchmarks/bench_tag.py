"""Timing of rings, distance and the surface-tagger at ~10k / ~100k / ~1M triangles.

    .venv/bin/python benchmarks/bench_tag.py [--sizes 10k,100k,1M] [--timeout 300]
    CARDIOMESH_VMTK_PYTHON=/work/vmtk-venv/bin/python .venv/bin/python benchmarks/bench_tag.py

Two comparisons with vmtk 1.5.2 (when ``CARDIOMESH_VMTK_PYTHON`` names its Python;
a relative path is taken from the current directory): the algorithm alone in
process (cardiomesh's function on a surface already read; vmtk's ``Execute()``),
"ratio" = vmtk / cardiomesh; and the whole process, file to file in a subprocess
(start-up, reading, checks, writing included): ``cardiomesh ...`` against the vmtk
script run the same way (``vmtk vmtksurfacetagger -ifile ... -method
array|cliparray|connectivity|... -ofile ...``, in a scratch folder, as vmtk's tagger
writes zigZagRing.vtp into its working directory), "command ratio" = vmtk /
cardiomesh.  Whole-process times are medians of ``--repeat`` runs (default 3; the
machine may be shared).  For harmonic-array the minimum triangle quality before and
after is shown for both.

Input (generated): an LV-like ellipsoid (semi-axes 25, 25, 45 mm) meshed as a
geodesic sphere (20·k² near-equilateral triangles), with the point array
``f`` = distance to a ring (z = 30 mm) and a reference "valve" disc surface in
that plane; σ = 8 mm.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from benchlib import parse_size, timed_peak, vmtk_python  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CARDIOMESH = [sys.executable, "-m", "cardiomesh_cli"]
SIGMA = 8.0




def geodesic_sphere(n_tris: int):
    """Icosahedron with each face split into k² triangles, projected on the unit sphere."""
    k = max(1, int(round((n_tris / 20) ** 0.5)))
    t = (1 + 5 ** 0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    i, j = i[keep], j[keep]
    idx = -np.ones((k + 1, k + 1), np.int64)
    idx[i, j] = np.arange(len(i))
    a, b = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = a + b <= k - 1
    t1 = np.stack([idx[a[up], b[up]], idx[a[up] + 1, b[up]], idx[a[up], b[up] + 1]], 1)
    dn = a + b <= k - 2
    t2 = np.stack([idx[a[dn] + 1, b[dn]], idx[a[dn] + 1, b[dn] + 1], idx[a[dn], b[dn] + 1]], 1)
    local = np.vstack([t1, t2])
    w0, w1 = i / k, j / k
    pts, tris = [], []
    for f_i, (p, q, r) in enumerate(F):
        P = (1 - w0 - w1)[:, None] * V[p] + w0[:, None] * V[q] + w1[:, None] * V[r]
        pts.append(P)
        tris.append(local + f_i * len(i))
    P = np.vstack(pts)
    T = np.vstack(tris)
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    key = np.round(P * 1e9).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    T = inv.reshape(-1)[T]
    P = P[first]
    # orientation: outward
    c = P[T]
    nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    flip = np.einsum("ij,ij->i", nrm, c.mean(1)) < 0
    T[flip] = T[flip][:, ::-1]
    return P, T


def make_inputs(n_tris: int, folder: Path):
    from cardiomesh_cli.kernels.distance import point_ring_distance
    from cardiomesh_cli.kernels.polylines import write_polylines
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.mesh import Surface

    P, T = geodesic_sphere(n_tris)
    P = P * [25.0, 25.0, 45.0]
    # the ring: where the ellipsoid meets z = 30
    rr = 25.0 * np.sqrt(1 - (30.0 / 45.0) ** 2)
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    ring = np.c_[rr * np.cos(th), rr * np.sin(th), np.full(th.size, 30.0)]
    f, _ = point_ring_distance(P, ring)
    s = Surface(P, T, np.ones(len(T), np.int32), {"f": f})
    write_mesh(s, folder / "surf.vtp")
    write_mesh(s, folder / "surf_vmtk.vtp", tags_array="CellEntityIds")
    write_polylines(folder / "ring.vtp", [ring], {"ring": [1]})
    # a valve disc (fan) in the ring plane
    disc_p = np.vstack([[0, 0, 30.0], ring])
    m = len(ring)
    disc_t = np.stack([np.zeros(m, np.int64), 1 + np.arange(m), 1 + (np.arange(m) + 1) % m], 1)
    write_mesh(Surface(disc_p, disc_t), folder / "valve.vtp")
    return len(T)




def min_quality(path, tags_array=None):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.quality import triangle_quality

    try:
        s = read_mesh(path, tags_array)
    except Exception:  # noqa: BLE001 - a benchmark reports, it does not fail
        return float("nan")
    return float(triangle_quality(s.points, s.triangles).min())


VMTK_DRIVER = r"""
import sys, time, json
cfg = json.loads(sys.argv[1])
from vmtk import vmtksurfacereader, vmtksurfacewriter
def read(p):
    r = vmtksurfacereader.vmtkSurfaceReader(); r.InputFileName = p; r.Execute(); return r.Surface
s = read(cfg["input"])
total = 0.0
for step in cfg["steps"]:
    if step["kind"] == "distance":
        from vmtk import vmtksurfacedistance
        t = vmtksurfacedistance.vmtkSurfaceDistance(); t.Surface = s; t.ReferenceSurface = read(step["ref"])
        t.DistanceArrayName = step["name"]
    else:
        from vmtk import vmtksurfacetagger
        t = vmtksurfacetagger.vmtkSurfaceTagger(); t.Surface = s
        for k, v in step["opts"].items():
            setattr(t, k, v)
    t0 = time.perf_counter(); t.Execute(); total += time.perf_counter() - t0
    s = t.Surface
w = vmtksurfacewriter.vmtkSurfaceWriter(); w.Surface = s; w.OutputFileName = cfg["output"]; w.Execute()
print(json.dumps({"seconds": total}))
"""


def run_vmtk(py, cfg, timeout):
    import json

    import tempfile

    try:
        # vmtk's tagger writes zigZagRing.vtp into its working folder: keep it out of the tree
        with tempfile.TemporaryDirectory() as scratch:
            r = subprocess.run([py, "-c", VMTK_DRIVER, json.dumps(cfg)], capture_output=True, text=True,
                               timeout=timeout, cwd=scratch)
    except subprocess.TimeoutExpired:
        return None, "timeout"
    if r.returncode != 0:
        return None, (r.stderr.strip().splitlines() or ["failed"])[-1][:60]
    for line in r.stdout.splitlines()[::-1]:
        if line.startswith("{"):
            return json.loads(line)["seconds"], ""
    return None, "no timing"


def vmtk_script_cmd(py: str, steps, inp: str, out: str):
    """The vmtk scripts of ``steps`` (the driver's configuration) as one ``vmtk``
    command line, file to file (steps chained with vmtk's own ``--pipe``)."""
    launcher = str(Path(py).parent / "vmtk")
    flags = {"Method": "-method", "ArrayName": "-array", "Value": "-value", "InsideTag": "-inside",
             "HarmonicRadius": "-harmonicradius", "HarmonicGenerateTag": "-harmonicgeneratetag"}
    cmd = [py, launcher]
    for k, step in enumerate(steps):
        if k:
            cmd.append("--pipe")
        if step["kind"] == "distance":
            cmd += ["vmtksurfacedistance", "-rfile", step["ref"], "-distancearray", step["name"]]
        else:
            cmd.append("vmtksurfacetagger")
            for key, v in step["opts"].items():
                cmd += [flags[key], str(v)]
        if k == 0:
            cmd += ["-ifile", inp]
    return cmd + ["-ofile", out]


def median_timed(cmd, timeout, env, repeat: int, cwd=None):
    """(median seconds of ``repeat`` runs, first error, largest peak MB)."""
    times, peaks = [], []
    for _ in range(max(1, repeat)):
        dt, err, peak = timed_peak(cmd, timeout, env, cwd)
        if dt is None:
            return None, err, peak
        times.append(dt)
        peaks.append(peak or 0.0)
    return float(np.median(times)), "", (max(peaks) or None)


def in_process(name, d: Path, rho: float):
    """(seconds of the algorithm alone, I/O excluded) for cardiomesh."""
    from cardiomesh_cli.algorithms import surface_tagger as tagging
    from cardiomesh_cli.reference import load_reference
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels.rings import extract_rings  # noqa: F401  (import cost outside the timing)

    import igl  # noqa: F401  (imports outside the timing, as the vmtk driver's)
    import robust_laplacian  # noqa: F401
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.sparse.linalg  # noqa: F401
    import scipy.spatial  # noqa: F401

    s = read_mesh(d / "surf.vtp")
    f = s.point_data["f"]
    valve, ring = load_reference(d / "valve.vtp"), load_reference(d / "ring.vtp")   # read outside the timing, as vmtk's
    t0 = time.perf_counter()
    if name == "distance (surface)":
        valve.distance(s.points)
    elif name == "distance (ring)":
        ring.distance(s.points)
    elif name == "simple-array":
        tagging.simple_array(s, f, SIGMA)
    elif name == "clip-array":
        tagging.clip_array(s, f, SIGMA)
    elif name == "clip-array --distance-to":
        dv, _ = valve.distance(s.points)
        tagging.clip_array(s, dv, SIGMA)
    elif name == "harmonic-array":
        tagging.harmonic_array(s, f, SIGMA, radius=rho)
    elif name == "connectivity":
        c = read_mesh(d / "o_clip.vtp")
        t0 = time.perf_counter()
        tagging.connectivity(c)
    elif name == "constant":
        tagging.constant(s, 3)
    elif name == "rings --between":
        c = read_mesh(d / "o_clip.vtp")
        t0 = time.perf_counter()
        tagging.tag_border_curves(c, 2, 1)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10k,100k,1M", help="comma-separated triangle counts (k, M suffixes)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per command")
    ap.add_argument("--only", default="", help="comma-separated command names to run (default: all)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each whole-process timing (the median is shown)")
    args = ap.parse_args(argv)
    from rich.console import Console
    from rich.table import Table

    vpy = vmtk_python()
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    only = {o.strip() for o in args.only.split(",") if o.strip()}
    table = Table(title=f"cardiomesh tagging (σ = {SIGMA} mm) vs vmtk 1.5.2" + ("" if vpy else " (vmtk not configured)")
                  + ": algorithm seconds (I/O excluded), ratio = vmtk / cardiomesh; 'command' = the whole process, "
                  f"file to file (median of {args.repeat}), command ratio = vmtk / cardiomesh; cardiomesh's peak "
                  "resident memory in MB")
    for col in ("triangles", "step", "cardiomesh s", "vmtk s", "ratio", "command s", "vmtk command s", "command ratio",
                "command MB", "note"):
        table.add_column(col, justify="right" if col not in ("step", "note") else "left")
    con = Console(width=190)
    for size in [parse_size(x) for x in args.sizes.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            n = make_inputs(size, d)
            S, V = str(d / "surf.vtp"), str(d / "surf_vmtk.vtp")
            rho = 3 * 2 * np.pi * 25 / (2 * np.sqrt(n / 2))   # ~3 edge lengths
            tag = lambda **o: {"kind": "tagger", "opts": o}   # noqa: E731
            dist = {"kind": "distance", "ref": str(d / "valve.vtp"), "name": "dv"}
            cases = [
                ("distance (surface)", ["distance", S, "--to", str(d / "valve.vtp"), "--name", "dv", "-o", str(d / "o_dist.vtp")], [dist], ""),
                ("distance (ring)", ["distance", S, "--to", str(d / "ring.vtp"), "--name", "dr", "-o", str(d / "o_ring.vtp")], None, "vmtk: no polyline distance"),
                ("simple-array", ["tag", "simple-array", S, "--array", "f", "--value", str(SIGMA), "-o", str(d / "o_simple.vtp")],
                 [tag(Method="array", ArrayName="f", Value=SIGMA)], ""),
                ("clip-array", ["tag", "clip-array", S, "--array", "f", "--value", str(SIGMA), "-o", str(d / "o_clip.vtp")],
                 [tag(Method="cliparray", ArrayName="f", Value=SIGMA)], ""),
                ("clip-array --distance-to", ["tag", "clip-array", S, "--distance-to", str(d / "valve.vtp"), "--value", str(SIGMA), "-o", str(d / "o_clipd.vtp")],
                 [dist, tag(Method="cliparray", ArrayName="dv", Value=SIGMA)], "vmtk: surfacedistance + tagger"),
                ("harmonic-array", ["tag", "harmonic-array", S, "--array", "f", "--value", str(SIGMA), "--radius", f"{rho:.4f}", "-o", str(d / "o_harm.vtp")],
                 [tag(Method="harmonic", ArrayName="f", Value=SIGMA, HarmonicRadius=rho, HarmonicGenerateTag=1)], ""),
                ("connectivity", ["tag", "connectivity", str(d / "o_clip.vtp"), "-o", str(d / "o_conn.vtp")], "conn", ""),
                ("constant", ["tag", "constant", S, "--inside-tag", "3", "-o", str(d / "o_const.vtp")], [tag(Method="constant", InsideTag=3)], ""),
                ("rings --between", ["rings", str(d / "o_clip.vtp"), "--between", "2,1", "-o", str(d / "o_rings.vtp")], None, "vmtk: none"),
            ]
            for name, cm, vm, note in cases:
                if only and name not in only:
                    continue
                t_cmd, err, peak = median_timed(CARDIOMESH + cm, args.timeout, env, args.repeat)
                t_cm = in_process(name, d, rho) if t_cmd else None
                t_vm, verr, t_vcmd = None, "", None
                vout = d / f"v_{name.split()[0]}{'_d' if '--distance-to' in name else ''}.vtp"
                if vpy and vm:
                    if vm == "conn":
                        cfg = {"input": str(d / "v_clip-array.vtp"), "steps": [tag(Method="connectivity")], "output": str(vout)}
                    else:
                        cfg = {"input": V, "steps": vm, "output": str(vout)}
                    t_vm, verr = run_vmtk(vpy, cfg, args.timeout)
                    with tempfile.TemporaryDirectory() as scratch:   # the whole vmtk process, file to file
                        t_vcmd, vcerr, _vpeak = median_timed(
                            vmtk_script_cmd(vpy, cfg["steps"], cfg["input"], str(d / f"vc_{vout.name}")),
                            args.timeout, env, args.repeat, cwd=scratch)
                    verr = verr or vcerr
                extra = note
                if name == "harmonic-array":
                    extra = f"min quality {min_quality(S):.2f} -> {min_quality(d / 'o_harm.vtp'):.2f}"
                    if t_vm:
                        extra += f" (vmtk {min_quality(vout, 'CellEntityIds'):.2f})"
                if name == "clip-array":
                    extra = f"min quality {min_quality(d / 'o_clip.vtp'):.2g}" + (f" (vmtk {min_quality(vout, 'CellEntityIds'):.2g})" if t_vm else "")
                ratio = f"{t_vm / t_cm:.1f}×" if (t_cm and t_vm) else ""
                cratio = f"{t_vcmd / t_cmd:.1f}×" if (t_cmd and t_vcmd) else ""
                table.add_row(f"{n:,}", name, f"{t_cm:.3f}" if t_cm else (err or "-"), f"{t_vm:.3f}" if t_vm else (verr or "-"),
                              ratio, f"{t_cmd:.2f}" if t_cmd else "-", f"{t_vcmd:.2f}" if t_vcmd else "-", cratio,
                              f"{peak:.0f}" if peak else "-", extra)
                print(f"{name} {n}: algorithm {t_cm} vs vmtk {t_vm}; command {t_cmd} vs vmtk {t_vcmd} {err or verr}",
                      file=sys.stderr, flush=True)
    con.print(table)


if __name__ == "__main__":
    main()
