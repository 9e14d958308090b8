"""Every malformed input (made by tests/badfiles.py from cardiomesh's own samples) is
rejected with one clear line (exit 2) or repaired and reported — never a traceback,
never a partial output file.  Each file is first shown to really carry its defect."""

from __future__ import annotations

import gzip
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from badfiles import (BAD_NAMES, DEFECTS, HUGE_VTK_INDEX, HUGE_VTP_INDEX, INF_IDS, N_DUPLICATED, N_HOLE,
                      NAN_IDS, NEGATIVE_INDEX, PUSH_MM, bad_base, bad_dir, make_bad_files)  # noqa: F401 (fixtures)

# valid geometry: they fail only with the extra requirement named here
PASS_DEFAULT = {"open_hole.vtp": "closed", "wall_without_tags.vtp": "tags", "lv_wall_in_metres.vtp": None}
# expected words in the one-line reason
REASON = {
    "empty_file.vtp": "empty file", "empty_mesh.vtp": "no cells", "truncated.vtu": "truncated",
    "truncated.vtk": "no cells", "nonmanifold_edge.vtp": "non-manifold", "flipped_patch.vtp": "orientation",
    "inward_normals.vtp": "inward", "duplicate_vertices.vtp": "coincident", "duplicate_triangles.vtp": "duplicate",
    "degenerate_triangles.vtp": "degenerate", "nan_coordinates.vtp": "non-finite", "inf_coordinates.vtp": "non-finite",
    "self_intersecting_wall.vtp": "self-intersecting", "binary_stl_named.vtp": "not a VTK XML file",
    "gzip_named.vtk": "gzip", "random_bytes.vtu": "not a VTK XML file", "huge_index.vtk": "out of range",
    "huge_index.vtp": "out of range", "negative_index.vtk": "out of range", "inverted_tets.vtu": "inverted",
}
REPAIRABLE = {"duplicate_vertices.vtp", "duplicate_triangles.vtp", "degenerate_triangles.vtp",
              "flipped_patch.vtp", "inward_normals.vtp", "inverted_tets.vtu", "nonmanifold_edge.vtp"}


# ------------------------------------------------------------------ numpy facts

def edge_counts(tris) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (sorted pairs) and how many triangles use each."""
    e = np.sort(np.asarray(tris)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def directed_edges(tris) -> np.ndarray:
    return np.asarray(tris)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)


def n_components(n_nodes: int, a, b) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_nodes, n_nodes))
    return connected_components(g, directed=False)[0]


def edge_adjacent_components(tris) -> int:
    """Number of components of triangles connected through shared edges."""
    e = np.sort(directed_edges(tris), axis=1)
    _, inv = np.unique(e, axis=0, return_inverse=True)
    tri = np.repeat(np.arange(len(tris)), 3)
    order = np.argsort(inv.ravel(), kind="stable")
    k, t = inv.ravel()[order], tri[order]
    same = k[1:] == k[:-1]
    return n_components(len(tris), t[:-1][same], t[1:][same])


def signed_volume(P, T) -> float:
    a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def areas(P, T) -> np.ndarray:
    return np.linalg.norm(np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]]), axis=1) / 2


def tet_volumes(P, t) -> np.ndarray:
    a, b, c, d = (P[t[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a)) / 6.0


def read(path):
    from cardiomesh_cli.io import read_mesh

    return read_mesh(path)


def xml_header(path) -> str:
    """The XML part of a VTK XML file written with appended raw data (complete file)."""
    data = path.read_bytes()
    assert data.rstrip().endswith(b"</VTKFile>")
    return data.split(b"<AppendedData")[0].decode()


def legacy_polygons(text: str) -> np.ndarray:
    body = text[text.index("POLYGONS"):].splitlines()[1:]
    return np.array([[int(v) for v in ln.split()] for ln in body if ln.strip()], dtype=object)


# ------------------------------------------------------------------ each defect is there

def _empty_file(p, base):
    assert p.stat().st_size == 0


def _empty_mesh(p, base):
    head = xml_header(p)
    assert head.startswith("<VTKFile") and 'type="PolyData"' in head
    assert head.count("<Piece ") == 1
    assert re.search(r'NumberOfPoints="0"\s', head) and re.search(r'NumberOfPolys="0"\s', head)


def _truncated_vtu(p, base, tmp_path):
    from cardiomesh_cli.io import write_mesh

    write_mesh(base["tets"], tmp_path / "complete.vtu")
    full = (tmp_path / "complete.vtu").read_bytes()
    cut = p.read_bytes()
    assert full.startswith(cut) and len(cut) == len(full) // 2
    assert b'format="appended"' in cut and b"<AppendedData" in cut
    assert b"</AppendedData>" not in cut and b"</VTKFile>" not in cut


def _truncated_vtk(p, base):
    text = p.read_text()
    assert text.startswith("# vtk DataFile") and "\nASCII\n" in text and "POLYGONS" not in text
    n = int(re.search(r"POINTS (\d+) double", text).group(1))
    values = text[text.index("double") + 6:].split()
    assert n == base["endo"].n_points and 0 < len(values) < 3 * n


def _nonmanifold(p, base):
    s = read(p)
    e, c = edge_counts(s.triangles)
    assert (c == 3).sum() == 1 and (c > 3).sum() == 0
    fin = s.triangles[-1]
    assert set(e[c == 3][0]) < set(fin)  # the fin stands on that edge ...
    assert (c == 1).sum() == 2 and np.isin(e[c == 1], fin).all()  # ... its two free edges: the only border
    assert s.n_cells == base["endo"].n_cells + 1


def _open_hole(p, base):
    s = read(p)
    assert s.n_cells == base["endo"].n_cells - N_HOLE
    e, c = edge_counts(s.triangles)
    assert set(np.unique(c)) == {1, 2}
    ring = e[c == 1]
    verts, deg = np.unique(ring, return_counts=True)
    assert np.all(deg == 2) and len(verts) == len(ring)  # a simple loop
    _, local = np.unique(ring, return_inverse=True)
    local = local.reshape(-1, 2)
    assert n_components(len(verts), local[:, 0], local[:, 1]) == 1  # one hole
    assert np.unique(s.triangles).size == s.n_points  # no stray vertex left in the hole


def flipped_triangles(s, base) -> np.ndarray:
    T0 = base["endo"].triangles
    assert np.array_equal(s.points, base["endo"].points) and s.n_cells == len(T0)
    same = np.all(s.triangles == T0, axis=1)
    rev = np.all(s.triangles == T0[:, ::-1], axis=1)
    assert np.all(same | rev)
    return np.flatnonzero(rev)


def _flipped_patch(p, base):
    s = read(p)
    flip = flipped_triangles(s, base)
    assert len(flip) == s.n_cells // 6
    assert edge_adjacent_components(s.triangles[flip]) == 1  # one connected patch
    _, c = np.unique(directed_edges(s.triangles), axis=0, return_counts=True)
    assert (c == 2).any()  # some directed edges used twice: inconsistent


def _inward(p, base):
    s = read(p)
    assert np.array_equal(s.triangles, base["endo"].triangles[:, ::-1])
    _, c = np.unique(directed_edges(s.triangles), axis=0, return_counts=True)
    assert np.all(c == 1)  # consistent ...
    v = signed_volume(s.points, s.triangles)
    assert v < 0 and v == pytest.approx(-signed_volume(base["endo"].points, base["endo"].triangles))  # ... inward


def _duplicate_vertices(p, base):
    s = read(p)
    assert s.n_points == 3 * s.n_cells
    assert np.array_equal(s.triangles, np.arange(s.n_points).reshape(-1, 3))  # every triangle has its own
    assert len(np.unique(s.points, axis=0)) == base["endo"].n_points  # ... coincident copies


def _duplicate_triangles(p, base):
    s = read(p)
    T0 = base["endo"].triangles
    assert s.n_cells == len(T0) + N_DUPLICATED
    assert len(np.unique(np.sort(s.triangles, axis=1), axis=0)) == len(T0)


def _degenerate(p, base):
    s = read(p)
    assert np.array_equal(s.triangles, base["endo"].triangles)  # closed, manifold connectivity
    a = areas(s.points, s.triangles)
    ref = areas(base["endo"].points, base["endo"].triangles).min()
    assert (a <= 1e-12 * ref).sum() == 6
    assert (a > 1e-6 * ref).sum() == s.n_cells - 6


def _nan(p, base):
    P = read(p).points
    assert np.array_equal(np.flatnonzero(~np.isfinite(P).all(1)), sorted(NAN_IDS))
    assert np.isnan(P[list(NAN_IDS), 1]).all() and np.isfinite(P[list(NAN_IDS)][:, [0, 2]]).all()


def _inf(p, base):
    P = read(p).points
    assert np.array_equal(np.flatnonzero(~np.isfinite(P).all(1)), sorted(INF_IDS))
    assert P[INF_IDS[0], 0] == np.inf and P[INF_IDS[1], 2] == -np.inf
    assert not np.isnan(P).any()


def _metres(p, base):
    s = read(p)
    np.testing.assert_allclose(s.points, base["wall"].points * 1e-3, rtol=1e-12)
    assert np.array_equal(s.tags, base["wall"].tags) and s.diagonal() < 0.1


def _self_intersecting(p, base):
    s, w = read(p), base["wall"]
    assert np.array_equal(s.triangles, w.triangles) and np.array_equal(s.tags, w.tags)
    moved = np.flatnonzero(np.linalg.norm(s.points - w.points, axis=1) > 1e-9)
    endo = np.unique(w.triangles[w.tags == 6])
    assert len(moved) > 10 and np.isin(moved, endo).all()
    x, r = s.points[moved, 0], np.hypot(s.points[moved, 1], s.points[moved, 2])
    # pushed 7 mm through the 4 mm wall: outside the epicardial ellipsoid (24 x 12 x 12 mm)
    np.testing.assert_allclose(r - np.hypot(w.points[moved, 1], w.points[moved, 2]), PUSH_MM)
    assert np.all((x / 24.0) ** 2 + (r / 12.0) ** 2 > 1.0)


def _binary_stl(p, base):
    data = p.read_bytes()
    n = int.from_bytes(data[80:84], "little")
    assert n == base["endo"].n_cells and len(data) == 84 + 50 * n
    assert not data.lstrip().startswith(b"<")


def _gzip(p, base):
    data = p.read_bytes()
    assert data[:2] == b"\x1f\x8b"
    assert gzip.decompress(data).startswith(b"# vtk DataFile")


def _random(p, base):
    data = p.read_bytes()
    assert len(data) == 4096 and len(set(data)) > 200  # spread over the byte values
    assert data[:2] != b"\x1f\x8b" and not data.lstrip().startswith((b"<", b"#", b"solid"))


def _index_legacy(value):
    def check(p, base):
        text = p.read_text()
        assert text.startswith("# vtk DataFile") and "\nASCII\n" in text
        n = int(re.search(r"POINTS (\d+) double", text).group(1))
        polys = legacy_polygons(text)
        bad = [(i, v) for i, row in enumerate(polys) for v in row[1:] if not 0 <= v < n]
        assert bad == [(len(polys) - 1, value)]
    return check


def _huge_vtp(p, base):
    root = ET.parse(p).getroot()
    piece = root.find("PolyData/Piece")
    n = int(piece.get("NumberOfPoints"))
    conn = [int(v) for v in piece.find("Polys/DataArray[@Name='connectivity']").text.split()]
    assert [v for v in conn if not 0 <= v < n] == [HUGE_VTP_INDEX] and conn[-1] == HUGE_VTP_INDEX
    assert piece.find("Polys/DataArray[@Name='connectivity']").get("type") == "Int64"


def _inverted(p, base):
    m, ref = read(p), base["tets"]
    assert np.array_equal(m.points, ref.points) and m.n_cells == ref.n_cells
    v, v0 = tet_volumes(m.points, m.cells), tet_volumes(ref.points, ref.cells)
    assert (v0 > 0).all()
    assert (v < 0).sum() == m.n_cells // 10
    np.testing.assert_allclose(np.abs(v), v0)


def _without_tags(p, base):
    cell_data = re.search(r"<CellData>(.*?)</CellData>", xml_header(p), re.S).group(1)
    assert "<DataArray" not in cell_data  # no cell array at all
    s = read(p)
    assert not s.has_tags and np.array_equal(s.triangles, base["wall"].triangles)


DEFECT_CHECKS = {
    "empty_file.vtp": _empty_file, "empty_mesh.vtp": _empty_mesh, "truncated.vtu": _truncated_vtu,
    "truncated.vtk": _truncated_vtk, "nonmanifold_edge.vtp": _nonmanifold, "open_hole.vtp": _open_hole,
    "flipped_patch.vtp": _flipped_patch, "inward_normals.vtp": _inward,
    "duplicate_vertices.vtp": _duplicate_vertices, "duplicate_triangles.vtp": _duplicate_triangles,
    "degenerate_triangles.vtp": _degenerate, "nan_coordinates.vtp": _nan, "inf_coordinates.vtp": _inf,
    "lv_wall_in_metres.vtp": _metres, "self_intersecting_wall.vtp": _self_intersecting,
    "binary_stl_named.vtp": _binary_stl, "gzip_named.vtk": _gzip, "random_bytes.vtu": _random,
    "huge_index.vtk": _index_legacy(HUGE_VTK_INDEX), "huge_index.vtp": _huge_vtp,
    "negative_index.vtk": _index_legacy(NEGATIVE_INDEX), "inverted_tets.vtu": _inverted,
    "wall_without_tags.vtp": _without_tags,
}


def test_every_bad_file_has_an_expectation(bad_dir):
    assert sorted(p.name for p in bad_dir.iterdir()) == BAD_NAMES == sorted(DEFECTS)
    assert len(BAD_NAMES) == 23
    for name in BAD_NAMES:
        assert name in PASS_DEFAULT or name in REASON, f"new bad file {name}: add its expected reason"
        assert name in DEFECT_CHECKS, f"new bad file {name}: add a check that its defect is there"


@pytest.mark.parametrize("name", BAD_NAMES)
def test_the_defect_is_there(bad_dir, bad_base, name, tmp_path):
    check = DEFECT_CHECKS[name]
    if check is _truncated_vtu:
        check(bad_dir / name, bad_base, tmp_path)
    else:
        check(bad_dir / name, bad_base)


def test_make_bad_files_is_deterministic(bad_dir, tmp_path):
    made = make_bad_files(tmp_path / "again")  # samples generated afresh
    assert sorted(made) == BAD_NAMES
    for name, path in made.items():
        assert path.read_bytes() == (bad_dir / name).read_bytes(), name
    assert sorted(p.name for p in (tmp_path / "again").iterdir()) == BAD_NAMES  # no temporary left


@pytest.mark.parametrize("name", BAD_NAMES)
def test_check_rejects_or_passes_as_documented(cli, bad_dir, name):
    path = bad_dir / name
    r = cli("check", path)
    assert "Traceback" not in r.err
    if name in PASS_DEFAULT:
        assert r.code == 0, r.err
        need = PASS_DEFAULT[name]
        if need:
            r2 = cli("check", path, "--require", need)
            assert r2.code == 2
            assert need.rstrip("s") in r2.err.lower() or "not closed" in r2.err
        else:
            assert "metres" in r.err
        return
    assert r.code == 2, r.err
    lines = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
    assert lines and all(str(path) in ln for ln in lines)
    assert any(REASON[name] in ln for ln in lines), lines


@pytest.mark.parametrize("name", BAD_NAMES)
def test_convert_never_writes_for_unreadable(cli, bad_dir, name, tmp_path):
    path = bad_dir / name
    out = tmp_path / "out.vtu"
    r = cli("convert", path, out)
    assert "Traceback" not in r.err
    if r.code != 0:
        assert r.code == 2
        assert not out.exists()
        lines = [ln for ln in r.err.splitlines() if ln.startswith("error:")]
        assert len(lines) == 1 and (str(path) in lines[0] or str(out) in lines[0])
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_repair_fixes_or_names_the_problem(cli, bad_dir, name, tmp_path):
    path = bad_dir / name
    out = tmp_path / ("fixed" + path.suffix)
    r = cli("repair", path, "-o", out)
    assert "Traceback" not in r.err
    if name in REPAIRABLE:
        assert r.code == 0, r.err
        assert cli("check", out).code == 0
    elif name in PASS_DEFAULT:
        assert r.code == 0
        assert "nothing to repair" in r.err
    else:
        assert r.code == 2
        assert not out.exists()


def test_info_describes_defects_with_exit_0(cli, bad_dir, bad_base):
    r = cli("info", bad_dir / "flipped_patch.vtp", "--json")
    assert r.code == 0
    d = r.json()
    assert d["topology"]["consistently_oriented"] is False
    # the inconsistent edges are the patch's border: edges between a flipped and a kept triangle
    T = bad_base["endo"].triangles
    flip = np.zeros(len(T), bool)
    flip[flipped_triangles(read(bad_dir / "flipped_patch.vtp"), bad_base)] = True
    e_flip, _ = edge_counts(T[flip])
    e_kept, _ = edge_counts(T[~flip])
    _, both = np.unique(np.vstack([e_flip, e_kept]), axis=0, return_counts=True)
    border = both == 2
    assert d["topology"]["inconsistent_edges"] == int(border.sum()) > 0
    r = cli("info", bad_dir / "open_hole.vtp", "--json")
    d = r.json()
    e, c = edge_counts(read(bad_dir / "open_hole.vtp").triangles)
    assert d["topology"]["boundary_edges"] == int((c == 1).sum()) > 0 and len(d["rings"]) == 1
    r = cli("info", bad_dir / "lv_wall_in_metres.vtp", "--json")
    assert "metres" in r.json()["unit_hint"]


@pytest.mark.parametrize("name", ("empty_file.vtp", "huge_index.vtk", "random_bytes.vtu"))
def test_info_exits_2_when_unreadable(cli, bad_dir, name):
    r = cli("info", bad_dir / name)
    assert r.code == 2 and "Traceback" not in r.err
    assert str(bad_dir / name) in r.err
