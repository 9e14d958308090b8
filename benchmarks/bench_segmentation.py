"""Segmentation-like surfaces: remesh figures before/after the crease handling, and
tetmesh auto on a repairable defective surface.

    .venv/bin/python benchmarks/bench_segmentation.py [--size 1.5] [--repeat 3] [--no-tetmesh]
        [--cases seg-lv-cavity,seg-lv-cavity-s5,lv-wall-stair,biv-wall-stair] [--tags-array tag]
        [--stages] [--no-tips] [--sweep 1,1.2,1.5,2,3] [FILE.vtp ...]

For each surface (the package samples: seg-lv-cavity at its 10 and at 5 Taubin
passes, lv-wall and biv-wall as a 1 mm segmentation gives them (``--staircase 1``),
biv-wall at 1.2 mm voxels (``biv-wall-stair12``), lv-wall at 1.5 mm (``lv-wall-stair15``), the RV
cavity and lv-endo at 1.5 mm (``rv-endo-stair15``, ``lv-endo-stair15``) and the open tube at 1.2 mm
(``tube-stair12``), not in the default cases,
and each FILE) it remeshes at --size with MMG's defaults (``--surface-kind smooth``,
what cardiomesh did before) and with the segmentation handling (``auto``), and
prints the edge range (share of edges in [h/2, 2h]), the worst triangle, and per
tag the triangles, the triangles its area and h ask for (area / (√3/4 h²)) and the
area change against the input and, for a staircased sample, against the parametric
surface it was made from (the truth: a staircase's risers are not surface, its
rounded creases lost area); the time is the median of --repeat runs.  A FILE
whose cap is wound against its wall is repaired first.  vmtk is run side by side
(once) when ``CARDIOMESH_VMTK_PYTHON`` names a Python with vmtk
(vmtksurfaceremeshing, -edgelength h, the tags as -entityidsarray).  Then tetmesh
auto meshes the sample remeshed at --size with a self-intersecting fold
(seg-lv-defects' fold builder): repair, then the conforming engine.

``--sweep 1,1.2,1.5,2,3``: instead, the segmentation handling alone at each of these sizes,
one table row per case and size (edges in range, worst triangle, the largest per-tag
area change against the truth where there is one, else the input, the largest
triangles/asked per tag, and whether the result is what `remesh` checks before writing
(``remeshing.result_requirements``: manifold, no degenerate triangle nor crossing, oriented and
closed where the input is); exit 1 if one is not): the sizes the tests do not cover (``--cases`` as above; the
1.2 mm biv-wall, the 1.5 mm lv-wall, RV cavity and lv-endo and the 1.2 mm tube included by default here).

``--stages``: per tag, the area after each stage of the segmentation handling (the
staircase, the crease rebuild, the first 5 pre-smoothing passes, the tip rebuild when on,
the whole pre-smoothing, the remeshed result), against the parametric surface and the
staircase: where a tag gains or loses its area.  ``--no-tips``: without the rebuild of thin
gaps' tips (``remeshing.STAIRCASE_TIPS``, on by default).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

def _tag_areas(s):
    from cardiomesh_cli.kernels import topology

    return topology.tag_areas(s.points, s.triangles, s.with_tags_or(0))


def figures(s, h, ref=None, truth=None):
    """Edge range, worst triangle and per tag: triangles (and the share of those its area
    and h ask for), area, its change against ``ref`` (the input) and against ``truth``
    (the parametric surface a staircase was made from, where there is one)."""
    from cardiomesh_cli.kernels import quality

    L = quality.edge_lengths(s.points, s.triangles)
    q = quality.triangle_quality(s.points, s.triangles)
    tags = s.with_tags_or(0)
    areas = _tag_areas(s)
    ref_a = None if ref is None else _tag_areas(ref)
    true_a = None if truth is None else _tag_areas(truth)
    per_tag = []
    for t, area in areas.items():
        n = int((tags == t).sum())
        asked = area / (np.sqrt(3) / 4 * h * h)
        change = ""
        if ref_a is not None and t in ref_a:
            change += f" {100 * (area / ref_a[t] - 1):+.1f}% input"
        if true_a is not None and t in true_a:
            change += f" {100 * (area / true_a[t] - 1):+.1f}% parametric"
        per_tag.append(f"tag {t}: {n} tris ({n / asked:.2f}x asked), {area:.0f} mm²{change}")
    inr = float(np.mean((L >= 0.5 * h) & (L <= 2 * h)))
    return (f"edges {L.min():.2f}-{L.max():.2f} (median {np.median(L):.2f}), {100 * inr:.2f}% in [h/2,2h]; "
            f"worst q {q.min():.3f}; " + "; ".join(per_tag))


def vmtk_remesh(path: Path, h: float, tags_array: str, ref=None, truth=None) -> str:
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from benchlib import vmtk_python  # a relative path too (the scripts run in scratch folders)

    vpy = vmtk_python()
    if not vpy:
        return "vmtk: not run (CARDIOMESH_VMTK_PYTHON unset)"
    out = Path(tempfile.mkdtemp()) / "vmtk.vtp"
    cmd = [vpy, "-m", "vmtk.vmtksurfaceremeshing", "-ifile", str(path), "-ofile", str(out),
           "-edgelength", str(h), "-elementsizemode", "edgelength", "-entityidsarray", tags_array]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return "vmtk: failed: " + (r.stderr.strip().splitlines() or ["?"])[-1][:80]
    from cardiomesh_cli.io import read_mesh

    return f"vmtk ({time.perf_counter() - t0:.1f} s): " + figures(read_mesh(out, tags_array=tags_array), h, ref, truth)


def stages(s, h, truth) -> list[str]:
    """Per-tag area after each stage of ``remeshing._mmg_remesh_passes`` on a staircase
    (the same calls, with no open rings), against the input and ``truth``."""
    from cardiomesh_cli.algorithms import remeshing as R
    from cardiomesh_cli.kernels import feature_smoothing as FS
    from cardiomesh_cli.mesh import Surface

    ref, true_a = _tag_areas(s), None if truth is None else _tag_areas(truth)
    tris, tags = s.triangles, s.with_tags_or(0)

    def row(label, m):
        a = _tag_areas(m)
        cells = []
        for t in sorted(a):
            c = f"tag {t} {100 * (a[t] / ref[t] - 1):+.2f}% input"
            if true_a is not None and t in true_a:
                c += f" {100 * (a[t] / true_a[t] - 1):+.2f}% parametric"
            cells.append(c)
        return f"    {label:<24}" + "; ".join(cells)

    out = [row("staircase", s)]
    V, G = (FS.sharpen_planar_creases(s.points, tris, tags) if R.STAIRCASE_SHARPEN else (s.points, tags))
    out.append(row("crease rebuild", Surface(V, tris, G)))
    V = FS.smooth_keeping_features(V, tris, G, 5)
    out.append(row("pre-smoothing 5", Surface(V, tris, G)))
    tips = np.zeros((0, 2), np.int64)
    if R.STAIRCASE_TIPS:
        V, tips = FS.reopen_thin_tips(V, tris, G)
        out.append(row("tip rebuild", Surface(V, tris, G)))
    V = FS.smooth_keeping_features(V, tris, G, R.STAIRCASE_PRESMOOTH - 5,
                                   feature_edges=R._with_tips(V, tris, G, R.crease_edges(V, tris, G, R.CREASE_ANGLE,
                                                                                         3.0 * h), tips))
    out.append(row(f"pre-smoothing {R.STAIRCASE_PRESMOOTH}", Surface(V, tris, G)))
    out.append(row("MMG and quality passes", R.remesh_surface(s, h, surface_kind="segmentation")))
    return out


#: the package cases: name -> (sample, generate() keywords)
CASES = {
    "seg-lv-cavity": ("seg-lv-cavity", {}),
    "seg-lv-cavity-s5": ("seg-lv-cavity", {"smoothing": 5}),
    "lv-wall-stair": ("lv-wall", {"staircase": 1.0}),
    "biv-wall-stair": ("biv-wall", {"staircase": 1.0}),
    "biv-wall-stair12": ("biv-wall", {"staircase": 1.2}),
    "lv-wall-stair15": ("lv-wall", {"staircase": 1.5}),
    # the RV blood pool's thin blade (MMG glued its two sheets at 1.5), a small cavity's cap
    # (the crease rebuild shrank it), a vessel along the voxel axis (told a staircase by the
    # second test only)
    "rv-endo-stair15": ("biv-rv-endo", {"staircase": 1.5}),
    "lv-endo-stair15": ("lv-endo", {"staircase": 1.5}),
    "tube-stair12": ("tube", {"staircase": 1.2}),
}
DEFAULT_CASES = ("seg-lv-cavity", "seg-lv-cavity-s5", "lv-wall-stair", "biv-wall-stair")


#: the sweep's default cases: every staircased sample and the capped cavity
SWEEP_CASES = ("biv-wall-stair12", "biv-wall-stair", "lv-wall-stair", "seg-lv-cavity", "lv-wall-stair15",
               "rv-endo-stair15", "lv-endo-stair15", "tube-stair12")


def sweep(sizes, case_keys) -> int:
    """The segmentation handling at each size: one row per case and size."""
    from rich.console import Console
    from rich.table import Table

    from cardiomesh_cli.algorithms.remeshing import remesh_surface, result_requirements
    from cardiomesh_cli.kernels import quality
    from cardiomesh_cli.samples import generate

    load0 = os.getloadavg()
    table = Table(title="remesh of segmentation-like surfaces (surface kind auto) by size")
    from cardiomesh_cli.validate import failures

    for col in ("case", "h mm", "s", "edges in \\[h/2, 2h]", "worst triangle", "largest tag area change",
                "largest tris / asked", "valid"):
        table.add_column(col, justify="left" if col == "case" else "right")
    worst_all = 1.0
    invalid = 0
    for key in case_keys:
        name, kw = CASES[key]
        s = generate(name, **kw)
        truth = generate(name) if "staircase" in kw else None
        ref = _tag_areas(truth if truth is not None else s)
        # what `remesh` checks before it writes (the command refuses its result otherwise; an
        # open surface, the tube, stays open)
        reqs = result_requirements(s)
        for h in sizes:
            t0 = time.perf_counter()
            out = remesh_surface(s, h)
            dt = time.perf_counter() - t0
            L = quality.edge_lengths(out.points, out.triangles)
            q = float(quality.triangle_quality(out.points, out.triangles).min())
            worst_all = min(worst_all, q)
            a = _tag_areas(out)
            tags = out.with_tags_or(0)
            change, ct = max(((a[t] / ref[t] - 1, t) for t in a if t in ref), key=lambda x: abs(x[0]))
            asked, at = max((int((tags == t).sum()) / (a[t] / (np.sqrt(3) / 4 * h * h)), t) for t in a)
            inr = float(np.mean((L >= 0.5 * h) & (L <= 2 * h)))
            bad = failures(out, reqs)
            invalid += bool(bad)
            table.add_row(key if h == sizes[0] else "", f"{h:g}", f"{dt:.2f}", f"{100 * inr:.2f} %",
                          ("[red]" if q < 0.3 else "") + f"{q:.3f}",
                          f"{100 * change:+.1f} % (tag {ct}, against the {'parametric' if truth is not None else 'input'})",
                          f"{asked:.2f}× (tag {at})", f"[red]{bad[0][:40]}" if bad else "yes")
    console = Console(width=max(150, Console().width))
    console.print(table)
    load1 = os.getloadavg()
    console.print(f"worst triangle over the sweep {worst_all:.3f} (target ≥ 0.3); {invalid} result(s) `remesh` "
                  f"would refuse; load average before {load0[0]:.2f}, after {load1[0]:.2f}")
    return 1 if invalid else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--size", type=float, default=1.5, help="target edge length (mm)")
    ap.add_argument("--tags-array", default="tag", help="cell array of the FILEs' tags")
    ap.add_argument("--repeat", type=int, default=3, help="runs per cardiomesh remesh (the median time is printed)")
    ap.add_argument("--cases", default=",".join(DEFAULT_CASES), help="comma-separated package cases: " + ", ".join(CASES))
    ap.add_argument("--no-tetmesh", action="store_true", help="skip the tetmesh row")
    ap.add_argument("--stages", action="store_true", help="per-tag area after each stage (staircases)")
    ap.add_argument("--no-tips", action="store_true", help="without the tip rebuild (STAIRCASE_TIPS)")
    ap.add_argument("--sweep", default=None, help="comma-separated sizes (mm): the quality sweep table instead")
    args = ap.parse_args(argv)
    if args.sweep:
        cases = args.cases if args.cases != ",".join(DEFAULT_CASES) else ",".join(SWEEP_CASES)
        return sweep([float(x) for x in args.sweep.split(",") if x.strip()], [c for c in cases.split(",") if c])
    if args.no_tips:
        from cardiomesh_cli.algorithms import remeshing

        remeshing.STAIRCASE_TIPS = False
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.algorithms.remeshing import remesh_surface
    from cardiomesh_cli.algorithms.repair import repair_surface
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.samples.segmentation import _add_fold
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    h = args.size
    cases = []
    for key in [c for c in args.cases.split(",") if c]:
        name, kw = CASES[key]
        # a staircased parametric sample is measured against the parametric surface too
        truth = generate(name) if "staircase" in kw else None
        cases.append((f"{key} (package sample {name} {kw or ''})".replace(" )", ")"), generate(name, **kw), None,
                      truth))
    for f in args.files:
        s, _ = repair_surface(read_mesh(f, tags_array=args.tags_array), self_intersections=False)
        cases.append((str(f), s, f, None))
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    for name, s, path, truth in cases:
        print(f"== {name}  (h = {h} mm, {s.n_cells} triangles)")
        print("  input:  " + figures(s, h, None, truth))
        if args.stages:
            print("  per stage (area change per tag):")
            print("\n".join(stages(s, h, truth)))
        for kind in ("smooth", "auto"):
            times = []
            for _ in range(max(1, args.repeat)):
                t0 = time.perf_counter()
                out = remesh_surface(s, h, surface_kind=kind)
                times.append(time.perf_counter() - t0)
            label = "before (MMG defaults)" if kind == "smooth" else "after (pre-smoothing, creases, quality pass)"
            print(f"  {label} {np.median(times):.2f} s: " + figures(out, h, s, truth))
        if path is None:
            tmp = Path(tempfile.mkdtemp()) / "surface.vtp"
            write_mesh(s, tmp)
            path = tmp
        print("  " + vmtk_remesh(path, h, args.tags_array if path in args.files else "CellEntityIds", s, truth))
    if not args.no_tetmesh:
        bad = _add_fold(remesh_surface(generate("seg-lv-cavity"), h), h)
        t0 = time.perf_counter()
        m, engine, notes = tetmesh(bad, size=h)
        print(f"== tetmesh auto, folded cavity (self-intersecting, remeshed at {h}): {engine}, "
              f"{m.n_cells} tets in {time.perf_counter() - t0:.1f} s; {notes[0][:90]}")
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
