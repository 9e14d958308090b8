"""Timing of curvature, extend, thickness, thicken and size at ~10k / ~100k / ~1M triangles.

    .venv/bin/python benchmarks/bench_size.py [--sizes 10k,100k,1M] [--timeout 300] [--only thickness]
    CARDIOMESH_VMTK_PYTHON=/work/vmtk-venv/bin/python .venv/bin/python benchmarks/bench_size.py

Every command runs file to file in a subprocess (start-up and I/O included), as
does the vmtk script on the same input when ``CARDIOMESH_VMTK_PYTHON`` names a
Python with vmtk 1.5.2; the last column is vmtk time / cardiomesh time.  A second
table compares the harmonic solve of ``extend`` with the bare factorisation +
solve it performs, and a third the thickness reached by thickening (cardiomesh
vs vmtksurfacethickening) on the thin sphere pair.

vmtksurfaceharmonicextension runs with -dirichletbcs 0: with its default (1) the
zero condition overwrites the known values on the border ring and 98% of the
extended region comes out exactly 0 (measured at 100k triangles).

vmtksurfacethickness needs a shim: it calls ``vtkThreshold.ThresholdBetween``, which
VTK deprecated in 9.1 and has since removed (the VTK 9.6 that the vmtk 1.5.2 wheel runs
on has no such method, so the script dies with an AttributeError).  For this benchmark only, the vmtk Python first installs a subclass of
vtkThreshold whose ``ThresholdBetween(lo, hi)`` sets the lower/upper thresholds and
THRESHOLD_BETWEEN (what the removed method did) into ``vtk`` and
``vtkmodules.vtkFiltersCore``, then runs the unmodified script through vmtk's own
``pypemain`` (``VMTK_THRESHOLD_SHIM``); nothing of the vmtk installation is edited or
copied.  The thickness rows are medians of 3 runs on each side, and the note gives
the largest and median |difference| between vmtk's Thickness array and ours.

Inputs (generated): a sphere pair (outer r = 12, inner r = 10 shifted by 1.5, so
the wall is 0.5 thick on one side; tags 1 inner, 2 outer) and a sphere with tag 1
on z > 0 where the array is known, tag 2 below.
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




def uv_sphere(n_tris: int, radius: float, centre=(0.0, 0.0, 0.0), inward: bool = False):
    import pyvista as pv

    r = max(8, int(round((n_tris / 2) ** 0.5)))
    s = pv.Sphere(radius=radius, center=centre, theta_resolution=r, phi_resolution=r)
    F = np.asarray(s.regular_faces, np.int64)
    return np.asarray(s.points, float), (F[:, ::-1].copy() if inward else F)


def make_shell(n_tris: int):
    from cardiomesh_cli.mesh import Surface

    Po, Fo = uv_sphere(n_tris // 2, 12.0)
    Pi, Fi = uv_sphere(n_tris // 2, 10.0, (1.5, 0.0, 0.0), inward=True)
    return Surface(np.vstack([Po, Pi]), np.vstack([Fo, Fi + len(Po)]),
                   np.r_[np.full(len(Fo), 2), np.full(len(Fi), 1)].astype(np.int32))


def make_cap_sphere(n_tris: int):
    from cardiomesh_cli.mesh import Surface

    P, F = uv_sphere(n_tris, 10.0)
    tags = np.where(P[F].mean(1)[:, 2] > 0, 1, 2).astype(np.int32)
    s = Surface(P, F, tags)
    s.point_data["f"] = P[:, 0] + 0.1 * P[:, 1] ** 2
    return s


def run(cmd, timeout):
    t = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, f"timeout > {timeout:.0f} s"
    dt = time.perf_counter() - t
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["?"])[-1]
        return None, f"failed (rc {p.returncode}): {last[:90]}"
    return dt, ""


#: run with the vmtk Python: give vtkThreshold back the ThresholdBetween method that
#: vmtksurfacethickness calls (gone from current VTK), then vmtk's own launcher
VMTK_THRESHOLD_SHIM = r"""
import sys
import vtk
import vtkmodules.vtkFiltersCore as _core
if not hasattr(_core.vtkThreshold, "ThresholdBetween"):
    class vtkThreshold(_core.vtkThreshold):
        def ThresholdBetween(self, lower, upper):
            self.SetLowerThreshold(lower)
            self.SetUpperThreshold(upper)
            self.SetThresholdFunction(_core.vtkThreshold.THRESHOLD_BETWEEN)
    _core.vtkThreshold = vtk.vtkThreshold = vtkThreshold
"""

#: vmtk's own launcher (the ``vmtk`` console script), after the shim
VMTK_LAUNCH = r"""
from vmtk.pypemain import main
sys.argv = ["vmtk"] + sys.argv[1:]
sys.exit(main())
"""

#: scripts that need the shim on current VTK
NEEDS_SHIM = {"vmtksurfacethickness"}


def vmtk_cmd(script: str, *args: str):
    py = vmtk_python()
    if not py:
        return None
    if script in NEEDS_SHIM:
        return [py, "-c", VMTK_THRESHOLD_SHIM + VMTK_LAUNCH, script, *args]
    vmtk = Path(py).parent / "vmtk"
    return [py, str(vmtk), script, *args]


VMTK_KERNEL = r"""
import json, sys, time
from vmtk import vmtksurfacereader
mod, cls, path, attrs = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
r = vmtksurfacereader.vmtkSurfaceReader(); r.InputFileName = path; r.Execute()
obj = getattr(__import__("vmtk." + mod, fromlist=[cls]), cls)()
obj.Surface = r.Surface
for k, v in attrs.items():
    setattr(obj, k, v)
t = time.perf_counter(); obj.Execute(); print("KERNEL", time.perf_counter() - t)
"""


def vmtk_kernel(mod: str, cls: str, path: Path, attrs: dict, timeout: float):
    """Seconds spent in the vmtk script's Execute() alone (no start-up, no I/O)."""
    import json

    py = vmtk_python()
    if not py:
        return None, "vmtk not available"
    code = (VMTK_THRESHOLD_SHIM + VMTK_KERNEL) if mod in NEEDS_SHIM else VMTK_KERNEL
    try:
        p = subprocess.run([py, "-c", code, mod, cls, str(path), json.dumps(attrs)],
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, f"timeout > {timeout:.0f} s"
    for line in p.stdout.splitlines():
        if line.startswith("KERNEL"):
            return float(line.split()[1]), ""
    last = (p.stderr.strip().splitlines() or ["?"])[-1]
    return None, f"failed: {last[:80]}"


def timed(fn, *args, **kw):
    t = time.perf_counter()
    fn(*args, **kw)
    return time.perf_counter() - t


def bench_kernels(sizes, timeout, work: Path):
    """In-process cardiomesh functions vs vmtk's Execute() on the same surface."""
    from cardiomesh_cli.algorithms.curvature import curvature
    from cardiomesh_cli.algorithms.harmonic_extension import harmonic_extend
    from cardiomesh_cli.algorithms.surface_thickness import thickness_field
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.algorithms.surface_thickening import thicken_surface

    rows = []
    for n in sizes:
        shell = make_shell(n)
        tau = thickness_field(shell.points, shell.triangles, shell.tags, [1], [2]).thickness
        shell.point_data["thickness"] = tau
        shell_f = work / f"kshell_{n}.vtp"
        write_mesh(shell, shell_f)
        cap = make_cap_sphere(n)
        cap_f = work / f"kcap_{n}.vtp"
        write_mesh(cap, cap_f)
        cases = [
            ("thickness", lambda: thickness_field(shell.points, shell.triangles, shell.tags, [1], [2]),
             ("vmtksurfacethickness", "vmtkSurfaceThickness", shell_f,
              {"InternalWallEntityIds": [1], "ExternalWallEntityIds": [2]}), shell.n_cells),
            ("extend", lambda: harmonic_extend(cap.points, cap.triangles, cap.tags, cap.point_data["f"], [1]),
             ("vmtksurfaceharmonicextension", "vmtkSurfaceHarmonicExtension", cap_f,
              {"InputArrayNames": ["f"], "ExtensionIds": [2], "UseNullDirichletBCs": 0}), cap.n_cells),
            ("thicken", lambda: thicken_surface(shell, "thickness", 1.5),
             ("vmtksurfacethickening", "vmtkSurfaceThickening", shell_f,
              {"ThicknessArrayName": "thickness", "ThicknessThreshold": 1.5}), shell.n_cells),
            ("curvature", lambda: curvature(cap.points, cap.triangles, "mean"),
             ("vmtksurfacecurvature", "vmtkSurfaceCurvature", cap_f, {"CurvatureType": "mean"}), cap.n_cells),
            ("curvature --method discrete", lambda: curvature(cap.points, cap.triangles, "mean", method="discrete"),
             ("vmtksurfacecurvature", "vmtkSurfaceCurvature", cap_f, {"CurvatureType": "mean"}), cap.n_cells),
        ]
        for name, ours, (mod, cls, path, attrs), ntri in cases:
            ours()  # warm the imports
            t_ours = min(timed(ours) for _ in range(2))
            t_vmtk, verr = vmtk_kernel(mod, cls, path, attrs, timeout)
            ratio = f"{t_vmtk / t_ours:.1f}×" if t_vmtk else "–"
            rows.append((name, ntri, t_ours, "", t_vmtk, verr, ratio))
            print(f"kernel {name} {ntri}: ours {t_ours:.3f} vmtk {t_vmtk} {verr}", file=sys.stderr, flush=True)
    return rows


def bench_commands(sizes, timeout, work: Path, only=()):
    from cardiomesh_cli.algorithms.surface_thickness import thickness_field
    from cardiomesh_cli.io import write_mesh

    rows = []
    for n in sizes:
        shell = make_shell(n)
        shell.point_data["thickness"] = thickness_field(shell.points, shell.triangles, shell.tags, [1], [2]).thickness
        shell_f = work / f"shell_{n}.vtp"
        write_mesh(shell, shell_f)
        cap = make_cap_sphere(n)
        cap_f = work / f"cap_{n}.vtp"
        write_mesh(cap, cap_f)
        o = lambda name: str(work / f"{name}_{n}.vtp")  # noqa: E731
        cases = [
            ("thickness", [*CARDIOMESH, "thickness", str(shell_f), "--internal", "1", "--external", "2", "-o", o("t")],
             vmtk_cmd("vmtksurfacethickness", "-ifile", str(shell_f), "-internalwallids", "1", "-externalwallids", "2",
                      "-ofile", o("vt")), shell.n_cells),
            ("extend", [*CARDIOMESH, "extend", str(cap_f), "--arrays", "f", "--from-tags", "1", "-o", o("e")],
             vmtk_cmd("vmtksurfaceharmonicextension", "-ifile", str(cap_f), "-iarrays", "f", "-extensionids", "2",
                      "-dirichletbcs", "0", "-ofile", o("ve")), cap.n_cells),
            ("thicken", [*CARDIOMESH, "thicken", str(shell_f), "--min", "1.5", "-o", o("k")],
             vmtk_cmd("vmtksurfacethickening", "-ifile", str(shell_f), "-thicknessarray", "thickness",
                      "-threshold", "1.5", "-ofile", o("vk")), shell.n_cells),
            ("curvature", [*CARDIOMESH, "curvature", str(cap_f), "--kind", "mean", "--name", "c", "-o", o("c")],
             vmtk_cmd("vmtksurfacecurvature", "-ifile", str(cap_f), "-type", "mean", "-ofile", o("vc")),
             cap.n_cells),
            ("size combine", [*CARDIOMESH, "size", "combine", str(shell_f), "--term", "thickness:alpha=0.5,min=0.3,max=2",
                              "--term", "thickness:alpha=2,beta=-0.5,min=0.3,max=2", "--smooth-name", "hs",
                              "-o", o("h")], None, shell.n_cells),
        ]
        for name, ours, theirs, ntri in cases:
            if only and name not in only:
                continue
            reps = 3 if name in ("thickness", "curvature", "thicken") else 1   # medians of 3 (a shared machine)
            t_ours, err, peak = median_run(ours, timeout, reps)
            t_vmtk, verr, vpeak = (None, "vmtk not available", None) if theirs is None else median_run(theirs, timeout, reps)
            if theirs is None and name == "size combine":
                verr = "no batch equivalent (vmtksurfaceresolution needs a window)"
            if name == "thickness" and t_ours and t_vmtk:
                verr = thickness_agreement(o("t"), o("vt"))
            ratio = f"{t_vmtk / t_ours:.1f}×" if (t_ours and t_vmtk) else "–"
            rows.append((name, ntri, t_ours, err, t_vmtk, verr, ratio, peak, vpeak))
            print(f"{name} {ntri}: ours {t_ours} {err} vmtk {t_vmtk} {verr}", file=sys.stderr, flush=True)
    return rows


def median_run(cmd, timeout, reps: int):
    """(median seconds of ``reps`` runs (the machine is shared), "", largest peak MB), or
    the first failure."""
    times, peaks = [], []
    for _ in range(reps):
        dt, err, peak = timed_peak(cmd, timeout)
        if dt is None:
            return None, err, peak
        times.append(dt)
        peaks.append(peak or 0.0)
    return float(np.median(times)), "", (max(peaks) or None)


def thickness_agreement(ours: str, theirs: str) -> str:
    """max / median |τ_cardiomesh − τ_vmtk| over the points (vmtk's array is 'Thickness')."""
    from cardiomesh_cli.io import read_mesh

    try:
        a, b = read_mesh(ours), read_mesh(theirs)
    except Exception as exc:  # noqa: BLE001  a benchmark note, not a failure
        return f"could not compare: {exc}"[:100]
    if "Thickness" not in b.point_data or a.n_points != b.n_points:
        return "vmtk wrote no Thickness array"
    d = np.abs(a.point_data["thickness"] - b.point_data["Thickness"])
    return f"|Δτ| max {d.max():.1e}, median {np.median(d):.1e} (τ median {np.median(a.point_data['thickness']):.3g})"


def bench_solver(sizes):
    """extend's harmonic solve vs the bare factorisation + solve of the same system."""
    from cardiomesh_cli.algorithms.harmonic_extension import harmonic_extend

    rows = []
    for n in sizes:
        s = make_cap_sphere(n)
        vals = np.stack([s.point_data["f"], s.points[:, 1], s.points[:, 2]], 1)
        harmonic_extend(s.points[:3], np.array([[0, 1, 2]]), np.array([1]), vals[:3], [1])  # imports
        t_ext = float("inf")
        for _ in range(3):  # best of 3 (the machine is shared)
            t = time.perf_counter()
            res = harmonic_extend(s.points, s.triangles, s.tags, vals, [1])
            t_ext = min(t_ext, time.perf_counter() - t)
        # the bare work: the same stiffness matrix (laplace.cotangent_laplacian), Dirichlet
        # elimination by slicing, one sparse Cholesky (CHOLMOD through cvxopt, as extend
        # uses), three right-hand sides
        import scipy.sparse as sp
        from cvxopt import cholmod, matrix, spmatrix

        from cardiomesh_cli.kernels.laplace import cotangent_laplacian

        t_bare = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            known = np.zeros(s.n_points, bool)
            known[s.triangles[s.tags == 1].ravel()] = True
            K, _rep = cotangent_laplacian(s.points, s.triangles[s.tags != 1])
            free = np.flatnonzero(~known)
            fixed = np.flatnonzero(known)
            Kf = K[free]
            Low = sp.tril(Kf[:, free]).tocoo()
            rhs = -(Kf[:, fixed] @ vals[fixed])
            A = spmatrix(Low.data, Low.row.astype(np.int64), Low.col.astype(np.int64), Low.shape)
            F = cholmod.symbolic(A, uplo="L")
            cholmod.numeric(A, F)
            B = matrix(np.asfortranarray(rhs))
            cholmod.solve(F, B)
            x = np.asarray(B)
            t_bare = min(t_bare, time.perf_counter() - t)
        err = float(np.abs(x - res.values[free]).max())
        rows.append((s.n_cells, t_ext, t_bare, t_ext / t_bare, err))
        print(f"solver {s.n_cells}: {t_ext:.3f} vs bare {t_bare:.3f}", file=sys.stderr, flush=True)
    return rows


def bench_thickening_quality(work: Path, timeout: float):
    """Thickness reached (min / fraction below 0.99 σ) on the thin sphere pair and the LV wall."""
    from cardiomesh_cli.algorithms.surface_thickness import thickness_field
    from cardiomesh_cli.algorithms.surface_thickening import thicken_points
    from cardiomesh_cli.io import read_mesh, write_mesh

    from cardiomesh_cli.samples import generate

    rows = []
    cases = [("sphere pair (0.5 → σ 1.5)", make_shell(20_000), [1], [2], [], 1.5),
             ("LV ellipsoid wall (σ 5)", generate("lv-wall"), [6], [7], [], 5.0),
             ("biventricular wall (σ 4)", generate("biv-wall"), [3], [1], [4], 4.0)]

    def stats(new, tau, thin, sigma):
        # min thickness / σ on the thin region, fraction below 0.99 σ, largest loss anywhere (mm)
        return (new[thin].min() / sigma, (new[thin] < 0.99 * sigma).mean(), float(np.max(tau - new)))

    for label, s, ints, ext, ints2, sigma in cases:
        rec = lambda P: thickness_field(P, s.triangles, s.tags, ints, ext, ints2).thickness  # noqa: E731
        tau = rec(s.points)
        thin = tau < sigma
        one = rec(thicken_points(s.points, s.triangles, tau, sigma).points)
        many = rec(thicken_points(s.points, s.triangles, tau, sigma, iterations=6, recompute=rec).points)
        entry = [label, stats(one, tau, thin, sigma), stats(many, tau, thin, sigma), None]
        cmd = None
        s2 = s.copy()
        s2.point_data["thickness"] = tau
        f = work / f"q_{len(rows)}.vtp"
        write_mesh(s2, f)
        out = work / f"q_{len(rows)}_vmtk.vtp"
        cmd = vmtk_cmd("vmtksurfacethickening", "-ifile", str(f), "-thicknessarray", "thickness",
                       "-threshold", str(sigma), "-entityidsarray", "CellEntityIds", "-ofile", str(out))
        if cmd is not None:
            dt, err = run(cmd, timeout)
            if dt is not None:
                v = read_mesh(out)
                if v.n_points == s.n_points:
                    entry[3] = stats(rec(v.points), tau, thin, sigma)
        rows.append(entry)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10k,100k,1M", help="comma-separated triangle counts (10k, 100k, 1M)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per command")
    ap.add_argument("--skip", default="", help="comma-separated parts to skip: commands, kernels, solver, quality")
    ap.add_argument("--only", default="", help="comma-separated rows of the commands table to run "
                                               "(thickness, extend, thicken, curvature, size combine; default all)")
    a = ap.parse_args()
    sizes = [parse_size(s) for s in a.sizes.split(",") if s.strip()]
    skip = {s.strip() for s in a.skip.split(",") if s.strip()}
    from rich.console import Console
    from rich.table import Table

    con = Console()
    with tempfile.TemporaryDirectory(prefix="bench_size_") as tmp:
        work = Path(tmp)
        if "commands" not in skip:
            t = Table(title="cardiomesh vs vmtk 1.5.2 (file to file, subprocess, seconds)")
            for c in ("command", "triangles", "cardiomesh s", "vmtk s", "vmtk / cardiomesh", "cardiomesh MB", "vmtk MB", "note"):
                t.add_column(c)
            mb = lambda v: f"{v:.0f}" if v else "–"  # noqa: E731
            for name, ntri, to, err, tv, verr, ratio, pk, vpk in bench_commands(sizes, a.timeout, work, {o.strip() for o in a.only.split(",") if o.strip()}):
                t.add_row(name, f"{ntri:,}", f"{to:.2f}" if to else err, f"{tv:.2f}" if tv else "–", ratio, mb(pk), mb(vpk),
                          verr if (not tv or name == "thickness") else "")
            con.print(t)
            con.print(f"load average after the commands: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores, shared)")
        if "kernels" not in skip:
            t = Table(title="kernels in process: cardiomesh function vs vmtk Execute() (no start-up or I/O, seconds)")
            for c in ("algorithm", "triangles", "cardiomesh s", "vmtk s", "vmtk / cardiomesh", "note"):
                t.add_column(c)
            for name, ntri, to, _e, tv, verr, ratio in bench_kernels(sizes, a.timeout, work):
                t.add_row(name, f"{ntri:,}", f"{to:.3f}", f"{tv:.3f}" if tv else "–", ratio, verr if not tv else "")
            con.print(t)
        if "solver" not in skip:
            t = Table(title="extend: harmonic solve vs bare factorisation + solve (3 components, in process)")
            for c in ("triangles", "extend s", "bare s", "ratio", "max |diff|"):
                t.add_column(c)
            for ntri, te, tb, r, e in bench_solver(sizes):
                t.add_row(f"{ntri:,}", f"{te:.3f}", f"{tb:.3f}", f"{r:.2f}", f"{e:.1e}")
            con.print(t)
        if "quality" not in skip:
            t = Table(title="thickening (α = 1): min thickness / σ on the thin region, its fraction below 0.99 σ, "
                            "largest thickness loss anywhere")
            for c in ("case", "cardiomesh 1 pass", "cardiomesh iterated", "vmtksurfacethickening"):
                t.add_column(c)
            fmt = lambda v: "–" if v is None else f"{v[0]:.3f} / {100 * v[1]:.1f}% / {v[2]:.2f}"  # noqa: E731
            for label, one, many, vm in bench_thickening_quality(work, a.timeout):
                t.add_row(label, fmt(one), fmt(many), fmt(vm))
            con.print(t)


if __name__ == "__main__":
    main()
