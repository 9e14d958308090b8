"""Distances from points to a surface, a polyline or a closed ring.

* :func:`point_surface_distance`: libigl's AABB queries; the sign (positive
  outside, negative inside) from the angle-weighted pseudonormal of the closest
  feature, as the paper does with VTK.  libigl holds the GIL, so large query sets
  are split over the cores in forked worker processes.
* :func:`point_polyline_distance` / :func:`point_ring_distance`: vectorised
  point-segment distances with a KD-tree broad phase on the segment midpoints
  and an exactness test (a closer segment cannot be outside the candidates),
  escalating the candidate count for the few points that fail it.  Memory is
  bounded by processing the queries in chunks.
* :func:`read_polylines` / :func:`write_polylines`: line files (VTP/VTK lines or
  polylines, or a CSV of ordered points) as used for rings.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError

#: below this many queries one process is used (forking costs ~50 ms)
PARALLEL_MIN_QUERIES = 150_000

def _n_workers() -> int:
    env = os.environ.get("CARDIOMESH_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


def _own_running() -> int:
    """Threads of this process in state R (the reader itself among them)."""
    n = 0
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/stat") as fh:
                n += fh.read().rsplit(")", 1)[1].split()[0] == "R"
        except (OSError, IndexError):
            pass
    return max(1, n)


def _running_others(samples: int = 5) -> int | None:
    """Runnable tasks of other processes right now (Linux ``/proc/loadavg`` minus
    this process's running threads; the median of a few samples 1 ms apart), or
    None where that is not available."""
    import time

    counts = []
    try:
        for k in range(samples):
            if k:
                time.sleep(0.001)
            with open("/proc/loadavg") as fh:
                total = int(fh.read().split()[3].split("/")[0])
            counts.append(total - _own_running())
    except (OSError, ValueError, IndexError):
        return None
    return max(0, sorted(counts)[len(counts) // 2])


def process_workers() -> int:
    """Forked workers for a split of libigl queries: ``CARDIOMESH_THREADS`` if set,
    else the cores that are idle now (at least 1).

    "Idle now" is the number of cores minus the other tasks runnable at this
    moment (``/proc/loadavg``); where that is not available, minus the 1-minute
    load average.  The 1-minute average lags: a run right after another
    CPU-bound command (a benchmark loop, a pipeline) saw a load of ~1 and used
    one core although the second was idle.  A split onto a busy core only adds
    fork and result-copy costs: the thickness command at 100k triangles on 2
    cores with one kept busy took 1.53 s split vs 1.22 s in one process
    (medians of 5)."""
    n = _n_workers()
    if os.environ.get("CARDIOMESH_THREADS"):
        return min(n, MAX_WORKERS)
    others = _running_others()
    if others is not None:
        return max(1, min(n, n - others, MAX_WORKERS))
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover
        return min(n, MAX_WORKERS)
    return max(1, min(n, int(n - load + 0.5), MAX_WORKERS))


#: shares whose forked child failed in the last :func:`forked_fill` (recomputed in the
#: parent: the values stay right, only the time is lost; tests assert 0)
LAST_FAILED_SHARES = 0
#: at most this many processes for a split (beyond, fork and copy costs dominate)
MAX_WORKERS = 8


def forked_fill(total: int, width: int, shares: list, run) -> np.ndarray:
    """A (total, width) float64 array filled by ``run(share, out)`` for each share: the
    first share here, each other one in a forked child writing into a shared anonymous
    mapping (no pickling, no pool; children leave by ``os._exit``).  A share whose child
    fails (or that cannot fork; every share without ``os.fork``) is computed here
    (``LAST_FAILED_SHARES`` counts the failed children).  libigl's queries hold the
    GIL, so this is how they use several cores; each query is independent, so the values
    are those of one process."""
    import mmap

    buf = mmap.mmap(-1, max(8, 8 * total * width))  # MAP_SHARED: the children's writes are seen here
    out = np.frombuffer(buf, np.float64, total * width).reshape(total, width)
    global LAST_FAILED_SHARES
    children: list[tuple[int, object]] = []
    can_fork = hasattr(os, "fork")
    here = list(shares if not can_fork else shares[:1])
    try:
        for share in (shares[1:] if can_fork else []):
            try:
                pid = os.fork()
            except OSError:  # no process to spare: this share here too
                here.append(share)
                continue
            if pid == 0:  # child: compute, write, leave without the parent's clean-up
                code = 1
                try:
                    run(share, out)
                    code = 0
                finally:
                    os._exit(code)
            children.append((pid, share))
        for share in here:
            run(share, out)
    finally:
        failed = [share for pid, share in children if os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) != 0]
    LAST_FAILED_SHARES = len(failed)
    for share in failed:  # a child died (e.g. out of memory): its share again, here
        run(share, out)
    result = out.copy()
    del out
    buf.close()
    return result


def _ranges(n: int, workers: int) -> list[tuple[int, int]]:
    b = np.linspace(0, n, workers + 1).astype(np.int64)
    return [(int(b[i]), int(b[i + 1])) for i in range(workers) if b[i + 1] > b[i]]


def _igl_distance(P, V, F, sign_type: str):
    """(S, I, C) from libigl.  Unsigned: the squared distances of the same AABB walk
    (``point_mesh_squared_distance``) and their square roots — what
    ``signed_distance(..., UNSIGNED)`` returns, bit for bit, ~10% sooner."""
    import igl

    if sign_type == "SIGNED_DISTANCE_TYPE_UNSIGNED":
        sq, I, C = igl.point_mesh_squared_distance(P, V, F)
        return np.sqrt(np.asarray(sq, np.float64)), np.asarray(I), np.asarray(C)
    S, I, C, _ = igl.signed_distance(P, V, F, sign_type=getattr(igl, sign_type))
    return np.asarray(S), np.asarray(I), np.asarray(C)


def point_surface_distance(points, surf_points, surf_tris, signed: bool = False, workers: int | None = None):
    """Distance from each point to a triangle surface.

    Returns ``(d, closest, face)``: (n,) distances (signed: positive outside,
    negative inside, by the pseudonormal of the closest feature; the reference
    must then be consistently oriented with outward normals), (n, 3) closest
    points and (n,) the index of the closest triangle.
    """
    import igl

    P = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    V = np.ascontiguousarray(surf_points, np.float64).reshape(-1, 3)
    F = np.ascontiguousarray(surf_tris, np.int64).reshape(-1, 3)
    n = len(P)
    if n == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64)
    if len(F) == 0:
        raise InputError("the reference surface has no triangles")
    sign_type = "SIGNED_DISTANCE_TYPE_PSEUDONORMAL" if signed else "SIGNED_DISTANCE_TYPE_UNSIGNED"
    workers = process_workers() if workers is None and n >= PARALLEL_MIN_QUERIES else (workers or 1)
    if workers <= 1 or n < PARALLEL_MIN_QUERIES:
        S, I, C = _igl_distance(P, V, F, sign_type)
        return np.asarray(S, np.float64), np.asarray(C, np.float64), np.asarray(I, np.int64)
    def run(share, out):  # columns: distance, closest triangle, closest point
        lo, hi = share
        S, I, C = _igl_distance(P[lo:hi], V, F, sign_type)
        out[lo:hi, 0], out[lo:hi, 1], out[lo:hi, 2:] = S, I, C

    R = forked_fill(n, 5, _ranges(n, workers), run)
    return R[:, 0], np.ascontiguousarray(R[:, 2:]), R[:, 1].astype(np.int64)


def _segment_distance(P, A, B):
    """Point-segment distances, P/A/B broadcastable (..., 3). Returns (d2, closest)."""
    AB = B - A
    L2 = np.einsum("...i,...i->...", AB, AB)
    t = np.einsum("...i,...i->...", P - A, AB)
    t = np.divide(t, L2, out=np.zeros_like(t), where=L2 > 0)
    np.clip(t, 0.0, 1.0, out=t)
    C = A + t[..., None] * AB
    D = P - C
    return np.einsum("...i,...i->...", D, D), C


def point_polyline_distance(points, poly_points, segments, upper_bound: float | None = None,
                            workers: int | None = None, return_index: bool = False):
    """Unsigned distance from each point to a set of segments.

    ``segments`` is (k, 2) indices into ``poly_points``.  Returns ``(d, closest)``,
    with ``return_index`` also the row of ``segments`` the closest point lies on
    (-1 where there is none).
    Exact: libigl's AABB tree over the segments (edges are simplices to it),
    split over the cores for large query sets.  With ``upper_bound``, points
    farther than it get ``inf`` (closest NaN) after a KD-tree pre-filter — fast
    when only a neighbourhood matters.
    """
    import igl

    P = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    X = np.ascontiguousarray(poly_points, np.float64).reshape(-1, 3)
    seg = np.asarray(segments, np.int64).reshape(-1, 2)
    n = len(P)
    if len(seg) == 0:
        raise InputError("the reference polyline has no segments")
    L = np.linalg.norm(X[seg[:, 0]] - X[seg[:, 1]], axis=1)
    rows = np.arange(len(seg))
    if (L > 0).any():
        seg, rows = seg[L > 0], rows[L > 0]
    seg = np.ascontiguousarray(seg, np.int64)
    d = np.full(n, np.inf)
    closest = np.full((n, 3), np.nan)
    which = np.full(n, -1, np.int64)
    sel = np.arange(n)
    if upper_bound is not None and n:
        from scipy.spatial import cKDTree

        mid = 0.5 * (X[seg[:, 0]] + X[seg[:, 1]])
        half = 0.5 * float(np.linalg.norm(X[seg[:, 0]] - X[seg[:, 1]], axis=1).max())
        md0, _ = cKDTree(mid).query(P, k=1, distance_upper_bound=float(upper_bound) + half, workers=_n_workers())
        sel = np.flatnonzero(np.isfinite(md0))
    if sel.size == 0:
        return (d, closest, which) if return_index else (d, closest)
    Q = np.ascontiguousarray(P[sel])
    workers = process_workers() if workers is None and len(Q) >= PARALLEL_MIN_QUERIES else (workers or 1)
    if workers <= 1 or len(Q) < PARALLEL_MIN_QUERIES:
        sq, i, c = igl.point_mesh_squared_distance(Q, X, seg)
        sq, c, i = np.asarray(sq), np.asarray(c), np.asarray(i, np.int64)
    else:
        def run(share, out):  # columns: squared distance, closest segment, closest point
            lo, hi = share
            sq_, i_, c_ = igl.point_mesh_squared_distance(Q[lo:hi], X, seg)
            out[lo:hi, 0], out[lo:hi, 1], out[lo:hi, 2:] = sq_, i_, c_

        R = forked_fill(len(Q), 5, _ranges(len(Q), workers), run)
        sq, i, c = R[:, 0], R[:, 1].astype(np.int64), R[:, 2:]
    dd = np.sqrt(np.maximum(sq, 0.0))
    if upper_bound is not None:
        within = dd <= upper_bound
        sel, dd, c, i = sel[within], dd[within], c[within], i[within]
    d[sel] = dd
    closest[sel] = c
    if return_index:
        which[sel] = rows[i]
        return d, closest, which
    return d, closest


def ring_segments(n: int) -> np.ndarray:
    i = np.arange(n, dtype=np.int64)
    return np.stack([i, (i + 1) % n], 1)


def point_ring_distance(points, ring_points):
    """Unsigned distance from each point to a closed loop of ordered points."""
    R = np.asarray(ring_points, np.float64).reshape(-1, 3)
    return point_polyline_distance(points, R, ring_segments(len(R)))


# ----------------------------------------------------------------- line files


def read_polylines(path: str | Path):
    """Read a line file: ``(points (n,3), segments (k,2), cell_data {name: (k,)})``.

    VTP/VTK with line or polyline cells (polylines are split into segments; their
    cell arrays repeated per segment), or a CSV/TXT of ordered X,Y,Z rows (one
    open polyline)."""
    path = Path(path)
    if not path.exists():
        raise InputError("no such file", path)
    ext = path.suffix.lower()
    if ext in (".csv", ".txt", ".xyz"):
        pts = read_points_csv(path)
        i = np.arange(len(pts) - 1)
        return pts, np.stack([i, i + 1], 1), {}
    if ext not in (".vtp", ".vtk"):
        raise InputError(f"unsupported line file {ext or '(no extension)'} (use .vtp, .vtk or .csv)", path)
    from .io.vtkio import _reader_for, _silence_vtk
    from vtk.util.numpy_support import vtk_to_numpy

    vtk = _silence_vtk()
    reader = _reader_for(path, vtk)
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if data is None or not data.IsA("vtkPolyData") or data.GetNumberOfPoints() == 0:
        raise InputError("unreadable or empty line file", path)
    pts = np.array(vtk_to_numpy(data.GetPoints().GetData()), np.float64)
    lines = data.GetLines()
    if lines.GetNumberOfCells() == 0:
        raise InputError("has no line cells", path, hint="give a polyline file such as the output of 'cardiomesh rings'")
    offsets = np.array(vtk_to_numpy(lines.GetOffsetsArray()), np.int64)
    conn = np.array(vtk_to_numpy(lines.GetConnectivityArray()), np.int64)
    if conn.size and (conn.min() < 0 or conn.max() >= len(pts)):
        raise InputError("line connectivity index out of range", path)
    sizes = np.diff(offsets)
    nseg = np.maximum(sizes - 1, 0)
    starts = np.repeat(offsets[:-1], nseg) + (np.arange(nseg.sum()) - np.repeat(np.cumsum(nseg) - nseg, nseg))
    segs = np.stack([conn[starts], conn[starts + 1]], 1)
    n_verts = data.GetVerts().GetNumberOfCells()
    cell_data = {}
    cd = data.GetCellData()
    n_cells_lines = lines.GetNumberOfCells()
    for i in range(cd.GetNumberOfArrays()):
        arr = cd.GetAbstractArray(i)
        if arr is None:
            continue
        if arr.IsA("vtkStringArray"):
            a = np.array([arr.GetValue(j) for j in range(arr.GetNumberOfValues())], dtype=object)
        elif arr.IsA("vtkDataArray"):
            a = np.array(vtk_to_numpy(arr))
        else:
            continue
        if a.shape[0] != data.GetNumberOfCells():
            continue
        a = a[n_verts:n_verts + n_cells_lines]  # VTK orders cells verts, lines, polys
        cell_data[arr.GetName() or f"array{i}"] = np.repeat(a, nseg, axis=0)
    if not np.all(np.isfinite(pts)):
        raise InputError("non-finite coordinates", path)
    return pts, segs, cell_data


def read_points_csv(path: str | Path) -> np.ndarray:
    """Ordered X,Y,Z rows (comma, semicolon or whitespace separated; a header line is skipped)."""
    path = Path(path)
    rows = []
    for ln, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(";", ",").replace("\t", ",").replace(" ", ",").split(",")
        parts = [p for p in parts if p]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows:
                continue  # header
            raise InputError(f"line {ln}: {line[:40]!r} is not X,Y,Z", path) from None
        if len(vals) != 3:
            raise InputError(f"line {ln}: expected 3 coordinates, got {len(vals)}", path)
        rows.append(vals)
    if len(rows) < 2:
        raise InputError("needs at least 2 points", path)
    pts = np.array(rows, np.float64)
    if not np.all(np.isfinite(pts)):
        raise InputError("non-finite coordinates", path)
    return pts


def write_polylines(path: str | Path, loops: list[np.ndarray], cell_arrays: dict[str, list] | None = None,
                    closed=True, provenance: str | None = None) -> Path:
    """Write each (n_i, 3) point list as one polyline cell (closed — one flag or
    one per loop — repeats the first point at the end), with per-loop cell arrays
    (ints, floats or strings)."""
    from .io import atomic_write
    from .io.vtkio import _silence_vtk
    from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

    path = Path(path)
    if path.suffix.lower() != ".vtp":
        raise InputError("line output must be .vtp", path)
    vtk = _silence_vtk()
    pts = np.concatenate([np.asarray(p, np.float64).reshape(-1, 3) for p in loops]) if loops else np.zeros((0, 3))
    sizes = np.array([len(p) for p in loops], np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if loops else np.zeros(0, np.int64)
    closed_each = [bool(closed)] * len(loops) if isinstance(closed, (bool, np.bool_)) else [bool(c) for c in closed]
    conn = []
    for s0, m, cl in zip(starts, sizes, closed_each):
        ids = np.arange(s0, s0 + m)
        conn.append(np.append(ids, s0) if cl else ids)
    conn = np.concatenate(conn).astype(np.int64) if conn else np.zeros(0, np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes + np.array(closed_each, np.int64))]).astype(np.int64)
    data = vtk.vtkPolyData()
    vp = vtk.vtkPoints()
    vp.SetData(numpy_to_vtk(np.ascontiguousarray(pts), deep=True))
    data.SetPoints(vp)
    ca = vtk.vtkCellArray()
    ca.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(conn, deep=True))
    data.SetLines(ca)
    for name, vals in (cell_arrays or {}).items():
        if len(vals) and isinstance(vals[0], str):
            sa = vtk.vtkStringArray()
            sa.SetName(name)
            for v in vals:
                sa.InsertNextValue(v)
            data.GetCellData().AddArray(sa)
        else:
            va = numpy_to_vtk(np.ascontiguousarray(np.asarray(vals)), deep=True)
            va.SetName(name)
            data.GetCellData().AddArray(va)
    if provenance:
        sa = vtk.vtkStringArray()
        sa.SetName("cardiomesh_provenance")
        sa.InsertNextValue(provenance)
        data.GetFieldData().AddArray(sa)

    def _w(tmp):
        w = vtk.vtkXMLPolyDataWriter()
        w.SetFileName(str(tmp))
        w.SetInputData(data)
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        if not w.Write():
            raise InputError("VTK could not write the file", path)

    atomic_write(path, _w)
    return path


# ----------------------------------------------------------------- references


class Reference:
    """What a distance is measured to: a triangle surface or a set of segments."""

    def __init__(self, path, surface=None, points=None, segments=None):
        self.path = Path(path)
        self.surface = surface
        self.points = points
        self.segments = segments

    @property
    def kind(self) -> str:
        return "surface" if self.surface is not None else "polyline"

    def distance(self, query, signed: bool = False):
        """(d, closest) from each query point."""
        if self.surface is not None:
            d, c, _ = point_surface_distance(query, self.surface.points, self.surface.triangles, signed=signed)
            return d, c
        if signed:
            raise InputError("--signed needs a reference surface; a polyline has no inside", self.path)
        return point_polyline_distance(query, self.points, self.segments)


def _vtk_counts(path: Path) -> tuple[int, int]:
    from .io.vtkio import _reader_for, _silence_vtk

    vtk = _silence_vtk()
    reader = _reader_for(path, vtk)
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if data is None or not data.IsA("vtkPolyData"):
        return -1, -1
    return data.GetNumberOfPolys() + data.GetNumberOfStrips(), data.GetNumberOfLines()


def load_reference(path, tags_array: str | None = None, signed: bool = False) -> Reference:
    """A reference for distances: a surface file, or a line file (VTP/VTK lines,
    CSV of ordered points)."""
    from .io import memory_entry
    from .options import load_surface

    path = Path(path)
    reqs = ("finite", "no_degenerate", "oriented") if signed else ("finite",)
    if memory_entry(path) is not None:  # a mesh made by an earlier pipeline step
        return Reference(path, surface=load_surface(path, tags_array, require=reqs))
    if not path.exists():
        raise InputError("no such file", path)
    ext = path.suffix.lower()
    if ext in (".csv", ".txt", ".xyz"):
        pts, segs, _ = read_polylines(path)
        return Reference(path, points=pts, segments=segs)
    if ext in (".vtp", ".vtk"):
        npoly, nline = _vtk_counts(path)
        if npoly == 0 and nline > 0:
            pts, segs, _ = read_polylines(path)
            return Reference(path, points=pts, segments=segs)
    s = load_surface(path, tags_array, require=reqs)
    return Reference(path, surface=s)


__all__ = ["Reference", "load_reference", "point_surface_distance", "point_polyline_distance", "point_ring_distance", "ring_segments",
           "read_polylines", "read_points_csv", "write_polylines"]
