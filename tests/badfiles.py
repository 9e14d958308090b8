"""Malformed input files, made by the test suite from cardiomesh's own samples.

``make_bad_files(folder)`` writes one file per defect class a robust mesh tool has
to reject (exit 2, one clear line) or repair and report.  The inputs are
``samples.generate("lv-endo")`` (closed LV endocardium + cap, tags 6/101),
``samples.generate("lv-wall")`` (closed LV wall, tags 5/6/7) and the conforming tet
mesh of that wall (``volume.tetmesh``).  Files a writer can produce are written by
cardiomesh's own writer (``io.write_mesh``); the ones whose defect no writer
produces (out-of-range indices, truncation, wrong content for the extension) are
written by hand.  Every random choice uses a fixed seed: the same bytes on every
call.  ``DEFECTS`` says, per file name, what is wrong with it.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

SEED = 20240611

#: file name → the defect it carries
DEFECTS = {
    "empty_file.vtp": "0 bytes",
    "empty_mesh.vtp": "valid VTK XML, 0 points, 0 cells",
    "truncated.vtu": "first half of the wall's tet mesh .vtu: the appended binary data is cut",
    "truncated.vtk": "legacy ASCII VTK of lv-endo cut in the middle of the POINTS block",
    "nonmanifold_edge.vtp": "lv-endo + one fin triangle: exactly 1 edge shared by 3 triangles",
    "open_hole.vtp": "lv-endo with 12 adjacent triangles removed: one hole (one boundary ring)",
    "flipped_patch.vtp": "lv-endo with one edge-connected patch of 1/6 of the triangles reversed",
    "inward_normals.vtp": "lv-endo with every triangle reversed: consistent, negative signed volume",
    "duplicate_vertices.vtp": "lv-endo as a triangle soup: 3 own (coincident) vertices per triangle",
    "duplicate_triangles.vtp": "lv-endo with its first 5 triangles listed twice",
    "degenerate_triangles.vtp": "lv-endo with 6 zero-area triangles: 2 collinear, 4 around 2 coincident vertices",
    "nan_coordinates.vtp": "lv-endo with y = NaN at 3 vertices",
    "inf_coordinates.vtp": "lv-endo with x = +inf at one vertex, z = -inf at another",
    "lv_wall_in_metres.vtp": "lv-wall with coordinates x 1e-3 (metres)",
    "self_intersecting_wall.vtp": "lv-wall with lateral endocardial vertices pushed 7 mm outward through the 4 mm wall",
    "binary_stl_named.vtp": "binary STL of lv-endo named .vtp",
    "gzip_named.vtk": "gzip-compressed legacy VTK of lv-endo named .vtk",
    "random_bytes.vtu": "4096 random bytes (fixed seed)",
    "huge_index.vtk": "legacy ASCII lv-endo whose last triangle uses index 2147483647",
    "huge_index.vtp": "XML ASCII lv-endo whose last triangle uses index 2**63-1",
    "negative_index.vtk": "legacy ASCII lv-endo whose last triangle uses index -5",
    "inverted_tets.vtu": "the wall's tet mesh with 1/10 of the tets (fixed seed) re-ordered to negative volume",
    "wall_without_tags.vtp": "lv-wall without its tag cell array",
}
BAD_NAMES = sorted(DEFECTS)

HUGE_VTK_INDEX = 2 ** 31 - 1
HUGE_VTP_INDEX = 2 ** 63 - 1
NEGATIVE_INDEX = -5
N_HOLE = 12            # triangles removed by open_hole.vtp
N_DUPLICATED = 5       # triangles repeated by duplicate_triangles.vtp
NAN_IDS = (3, 17, 40)  # vertices with y = NaN
INF_IDS = (5, 60)      # x = +inf, z = -inf
PUSH_MM = 7.0          # self_intersecting_wall.vtp: outward push of the endocardium


def base_meshes() -> dict:
    """The three meshes every file is derived from: lv-endo, lv-wall, its tet mesh."""
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    endo = generate("lv-endo")
    wall = generate("lv-wall")
    tets, engine, _ = tetmesh(wall, engine="conforming")
    assert engine == "conforming"
    return {"endo": endo, "wall": wall, "tets": tets}


# ------------------------------------------------------------------ hand-written formats

def _num(v) -> str:
    return repr(float(v))  # shortest round-trip text, also for nan/inf


def legacy_vtk_ascii(points, tris, title="cardiomesh test input") -> str:
    """Legacy VTK POLYDATA in ASCII (the writer only writes binary legacy files)."""
    pts = "".join(f"{_num(x)} {_num(y)} {_num(z)}\n" for x, y, z in np.asarray(points, float))
    polys = "".join(f"3 {int(a)} {int(b)} {int(c)}\n" for a, b, c in np.asarray(tris))
    return (f"# vtk DataFile Version 3.0\n{title}\nASCII\nDATASET POLYDATA\n"
            f"POINTS {len(points)} double\n{pts}POLYGONS {len(tris)} {4 * len(tris)}\n{polys}")


def xml_polydata_ascii(points, tris) -> str:
    """VTK XML PolyData with ASCII Int64 connectivity (the writer writes appended binary)."""
    pts = " ".join(_num(v) for v in np.asarray(points, float).ravel())
    conn = " ".join(str(int(v)) for v in np.asarray(tris).ravel())
    offs = " ".join(str(3 * (i + 1)) for i in range(len(tris)))
    return ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
            'header_type="UInt64">\n <PolyData>\n'
            f'  <Piece NumberOfPoints="{len(points)}" NumberOfVerts="0" NumberOfLines="0" NumberOfStrips="0" '
            f'NumberOfPolys="{len(tris)}">\n'
            f'   <Points>\n    <DataArray type="Float64" NumberOfComponents="3" format="ascii">{pts}</DataArray>\n'
            '   </Points>\n   <Polys>\n'
            f'    <DataArray type="Int64" Name="connectivity" format="ascii">{conn}</DataArray>\n'
            f'    <DataArray type="Int64" Name="offsets" format="ascii">{offs}</DataArray>\n'
            '   </Polys>\n  </Piece>\n </PolyData>\n</VTKFile>\n')


# ------------------------------------------------------------------ patch selection

def _centroids(s):
    return s.points[s.triangles].mean(1)


def nearest_patch(s, towards, k: int) -> np.ndarray:
    """The k triangles whose centroids are nearest to the surface point closest to
    ``towards``; asserts they form one edge-connected patch."""
    from cardiomesh_cli.kernels.topology import edge_components

    c = _centroids(s)
    seed = c[np.argmin(np.linalg.norm(c - np.asarray(towards, float), axis=1))]
    patch = np.sort(np.argsort(np.linalg.norm(c - seed, axis=1), kind="stable")[:k])
    mask = np.zeros(s.n_cells, bool)
    mask[patch] = True
    _, lab = edge_components(s.triangles, mask)
    assert len(np.unique(lab[patch])) == 1, "patch is not edge-connected"
    return patch


def _degenerate_points(s) -> tuple[np.ndarray, list[int]]:
    """Points of ``s`` with 2 triangles made collinear (a vertex moved to the midpoint
    of the opposite edge) and 2 vertices moved onto a neighbour (each makes the 2
    triangles of that edge zero-area).  Seeds are ENDO triangles away from the cap
    whose neighbourhoods do not overlap."""
    P, T = s.points.copy(), s.triangles
    used = np.zeros(len(P), bool)
    cand = np.flatnonzero((s.tags == 6) & (_centroids(s)[:, 0] > 0.0))
    seeds = []
    for t in cand:  # stops after 4 seeds
        i, j, k = T[t]
        if used[[i, j, k]].any():
            continue
        if len(seeds) < 2:
            P[k] = 0.5 * (P[i] + P[j])
        else:
            P[k] = P[i]
        seeds.append(int(t))
        used[T[np.any(T == k, axis=1)].ravel()] = True  # the moved vertex's whole star
        if len(seeds) == 4:
            break
    assert len(seeds) == 4
    return P, seeds


# ------------------------------------------------------------------ the files

def make_bad_files(folder: Path, base: dict | None = None) -> dict[str, Path]:
    """Write every malformed file of ``DEFECTS`` into ``folder``; returns name → path.
    ``base`` (from :func:`base_meshes`) saves regenerating the samples."""
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.mesh import Surface, VolumeMesh

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base = base or base_meshes()
    endo, wall, vol = base["endo"], base["wall"], base["tets"]
    Pe, Te, tags_e = endo.points, endo.triangles, endo.tags
    rng = np.random.default_rng(SEED)
    out = {name: folder / name for name in BAD_NAMES}

    def surface(name, points, tris, tags=None):
        write_mesh(Surface(points, tris, tags), out[name])

    # empty
    out["empty_file.vtp"].write_bytes(b"")
    surface("empty_mesh.vtp", np.zeros((0, 3)), np.zeros((0, 3), np.int64))

    # truncated: cut inside the appended (binary) data of a .vtu, inside POINTS of a .vtk
    full_path = folder / "tets-complete.vtu"
    write_mesh(vol, full_path)
    full = full_path.read_bytes()
    full_path.unlink()
    cut = len(full) // 2
    assert full.index(b"<AppendedData") < cut < full.index(b"</AppendedData>")
    out["truncated.vtu"].write_bytes(full[:cut])
    txt = legacy_vtk_ascii(Pe, Te, "truncated")
    a, b = txt.index("POINTS"), txt.index("POLYGONS")
    out["truncated.vtk"].write_text(txt[:(a + b) // 2])

    # topology
    i, j, k = Te[0]
    n = np.cross(Pe[j] - Pe[i], Pe[k] - Pe[i])
    apex = 0.5 * (Pe[i] + Pe[j]) + 3.0 * n / np.linalg.norm(n)  # a fin standing on edge i-j
    surface("nonmanifold_edge.vtp", np.vstack([Pe, apex]), np.vstack([Te, [[i, j, len(Pe)]]]),
            np.append(tags_e, tags_e[0]))
    hole = nearest_patch(endo, (8.0, 0.0, 10.0), N_HOLE)
    keep = np.ones(len(Te), bool)
    keep[hole] = False
    opened = endo.select_cells(keep)  # compacted: the hole's inner vertices go too
    surface("open_hole.vtp", opened.points, opened.triangles, opened.tags)
    flip = nearest_patch(endo, (0.0, 0.0, 10.0), len(Te) // 6)
    T3 = Te.copy()
    T3[flip] = T3[flip][:, ::-1]
    surface("flipped_patch.vtp", Pe, T3, tags_e)
    surface("inward_normals.vtp", Pe, Te[:, ::-1], tags_e)

    # duplicates and degenerates
    soup = Pe[Te].reshape(-1, 3)
    surface("duplicate_vertices.vtp", soup, np.arange(len(soup)).reshape(-1, 3), tags_e)
    surface("duplicate_triangles.vtp", Pe, np.vstack([Te, Te[:N_DUPLICATED]]),
            np.concatenate([tags_e, tags_e[:N_DUPLICATED]]))
    P4, _ = _degenerate_points(endo)
    surface("degenerate_triangles.vtp", P4, Te, tags_e)

    # non-finite coordinates
    P5 = Pe.copy()
    P5[list(NAN_IDS), 1] = np.nan
    surface("nan_coordinates.vtp", P5, Te, tags_e)
    P6 = Pe.copy()
    P6[INF_IDS[0], 0] = np.inf
    P6[INF_IDS[1], 2] = -np.inf
    surface("inf_coordinates.vtp", P6, Te, tags_e)

    # the wall: units, self-intersection, missing tags
    surface("lv_wall_in_metres.vtp", wall.points * 1e-3, wall.triangles, wall.tags)
    P7 = wall.points.copy()
    ends = np.unique(wall.triangles[wall.tags == 6])
    x, y = P7[ends, 0], P7[ends, 1]
    sel = ends[(y > 3.0) & (np.abs(x - 6.0) < 6.0)]
    r = np.hypot(P7[sel, 1], P7[sel, 2])
    P7[sel, 1:] *= ((r + PUSH_MM) / r)[:, None]
    surface("self_intersecting_wall.vtp", P7, wall.triangles, wall.tags)
    write_mesh(wall, out["wall_without_tags.vtp"], drop_tags=True)

    # content that does not match the extension
    stl = folder / "binary_stl_named.stl"
    write_mesh(endo, stl, drop_tags=True)
    stl.replace(out["binary_stl_named.vtp"])
    legacy = folder / "gzip_named-plain.vtk"
    write_mesh(endo, legacy)
    out["gzip_named.vtk"].write_bytes(gzip.compress(legacy.read_bytes(), mtime=0))
    legacy.unlink()
    out["random_bytes.vtu"].write_bytes(rng.bytes(4096))

    # out-of-range connectivity
    def with_last_index(v):
        t = Te.astype(object)  # 2**63-1 and -5 as exact Python ints
        t[-1, 2] = v
        return t
    out["huge_index.vtk"].write_text(legacy_vtk_ascii(Pe, with_last_index(HUGE_VTK_INDEX), "index out of range"))
    out["huge_index.vtp"].write_text(xml_polydata_ascii(Pe, with_last_index(HUGE_VTP_INDEX)))
    out["negative_index.vtk"].write_text(legacy_vtk_ascii(Pe, with_last_index(NEGATIVE_INDEX), "negative index"))

    # inverted tets
    t8 = vol.cells.copy()
    inv = np.sort(rng.choice(len(t8), size=len(t8) // 10, replace=False))
    t8[inv] = t8[inv][:, [0, 2, 1, 3]]
    write_mesh(VolumeMesh(vol.points, t8, "tetra", vol.volume_tags, vol.faces, vol.face_tags),
               out["inverted_tets.vtu"])

    assert all(p.is_file() for p in out.values())
    return out


@pytest.fixture(scope="session")
def bad_base() -> dict:
    """The meshes the bad files are derived from (see :func:`base_meshes`)."""
    return base_meshes()


@pytest.fixture(scope="session")
def bad_dir() -> Path:
    """The folder holding every file of ``BAD_NAMES``: ``conftest.BAD``, written once
    when the session starts (conftest's ``pytest_sessionstart``), not a second time."""
    from conftest import BAD

    assert sorted(p.name for p in BAD.iterdir()) == sorted(BAD_NAMES)
    return BAD
