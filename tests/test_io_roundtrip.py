"""Write-read round trips: geometry, tags and (where the format can) arrays survive."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cardiomesh_cli.io import read_mesh, write_mesh
from cardiomesh_cli.mesh import Surface, VolumeMesh
from conftest import DATA, icosphere

SURFACE_TAG_FORMATS = [".vtp", ".vtu", ".vtk", ".msh", ".mesh", ".xdmf", ".inp", ".pts"]
VOLUME_FORMATS = [".vtu", ".vtk", ".msh", ".mesh", ".xdmf", ".inp", ".pts"]
ARRAY_FORMATS = {".vtp", ".vtu", ".vtk", ".xdmf"}


def canon(cells, tags, extra=None):
    """Cells with their tags in a canonical order (Gmsh groups elements by tag)."""
    order = np.lexsort(np.asarray(cells).T[::-1])
    out = [np.asarray(cells)[order], np.asarray(tags)[order]]
    if extra is not None:
        out.append(np.asarray(extra)[order])
    return out


def _surface():
    p, f = icosphere(5.0, 1)
    tags = (np.arange(len(f)) % 3 + 4).astype(np.int32)
    return Surface(p, f, tags, point_data={"h": np.linspace(0.5, 1.5, len(p))},
                   cell_data={"q": np.linspace(0, 1, len(f))})


def _volume():
    m = read_mesh(DATA / "lv_ellipsoid_wall.mesh")
    assert isinstance(m, VolumeMesh)
    m.point_data["h"] = np.linspace(1, 2, m.n_points)
    return m


@pytest.mark.parametrize("ext", SURFACE_TAG_FORMATS)
def test_surface_roundtrip(tmp_path, ext):
    s = _surface()
    out = tmp_path / f"s{ext}"
    write_mesh(s, out)
    r = read_mesh(out)
    assert isinstance(r, Surface)
    assert np.allclose(r.points, s.points, atol=1e-12)
    for a, b in zip(canon(r.triangles, r.tags), canon(s.triangles, s.tags)):
        assert np.array_equal(a, b)
    if ext in ARRAY_FORMATS:
        assert np.array_equal(r.triangles, s.triangles)
        assert np.allclose(r.point_data["h"], s.point_data["h"])
        assert np.allclose(r.cell_data["q"], s.cell_data["q"])


@pytest.mark.parametrize("ext", VOLUME_FORMATS)
def test_volume_roundtrip(tmp_path, ext):
    m = _volume()
    out = tmp_path / f"v{ext}"
    write_mesh(m, out)
    r = read_mesh(out)
    assert isinstance(r, VolumeMesh) and r.cell_type == "tetra"
    assert np.allclose(r.points, m.points, atol=1e-12)
    for a, b in zip(canon(r.cells, r.volume_tags), canon(m.cells, m.volume_tags)):
        assert np.array_equal(a, b)
    for a, b in zip(canon(r.faces, r.face_tags), canon(m.faces, m.face_tags)):
        assert np.array_equal(a, b)
    assert set(np.unique(r.face_tags)) == {5, 6, 7} and set(np.unique(r.volume_tags)) == {8}
    if ext in ARRAY_FORMATS:
        assert np.allclose(r.point_data["h"], m.point_data["h"])


@pytest.mark.parametrize("version", ["2.2", "4.1"])
def test_gmsh_versions_keep_every_tag(tmp_path, version):
    m = _volume()
    out = tmp_path / "v.msh"
    write_mesh(m, out, msh_version=version)
    assert f"$MeshFormat\n{version}" in out.read_text()[:40]
    r = read_mesh(out)
    for a, b in zip(canon(r.faces, r.face_tags), canon(m.faces, m.face_tags)):
        assert np.array_equal(a, b)


def test_carp_writes_fibres_and_surf(tmp_path):
    m = _volume()
    rng = np.random.default_rng(0)
    fib = rng.normal(size=(m.n_cells, 3))
    m.cell_data["fibers"] = fib / np.linalg.norm(fib, axis=1, keepdims=True)
    written = write_mesh(m, tmp_path / "heart.pts")
    names = {p.name for p in written}
    assert names == {"heart.pts", "heart.elem", "heart.surf", "heart.lon"}
    r = read_mesh(tmp_path / "heart.elem")
    assert np.array_equal(r.volume_tags, m.volume_tags)
    assert np.allclose(r.cell_data["fibers"], m.cell_data["fibers"], atol=1e-8)
    assert (tmp_path / "heart.elem").read_text().split("\n")[1].startswith("Tt ")


@pytest.mark.parametrize("ext", [".stl", ".ply", ".obj", ".off"])
def test_tagless_formats_refuse_tags(cli, tmp_path, ext):
    out = tmp_path / f"s{ext}"
    r = cli("convert", DATA / "lv_ellipsoid_wall.vtp", out)
    assert r.code == 2 and "cannot store tags" in r.err and not out.exists()
    r = cli("convert", DATA / "lv_ellipsoid_wall.vtp", out, "--drop-tags")
    assert r.code == 0 and out.exists()
    back = read_mesh(out)
    assert back.n_cells == read_mesh(DATA / "lv_ellipsoid_wall.vtp").n_cells and back.tags is None


def test_convert_keeps_tags_and_reports_source_array(cli, tmp_path):
    out = tmp_path / "wall.msh"
    r = cli("convert", DATA / "lv_ellipsoid_wall.vtp", out)
    assert r.code == 0, r.err
    assert "reading tags from cell array 'tag'" in r.err
    d = cli("info", out, "--json").json()
    src = read_mesh(DATA / "lv_ellipsoid_wall.vtp")
    assert {t["tag"]: t["cells"] for t in d["tags"]} == {int(t): int((src.tags == t).sum()) for t in (5, 6, 7)}


def test_tags_array_option(cli, tmp_path):
    r = cli("info", DATA / "lv_ellipsoid_wall.vtp", "--tags-array", "nope")
    assert r.code == 2 and "no cell array 'nope'" in r.err and "tag" in r.err
    out = tmp_path / "w.vtp"
    assert cli("convert", DATA / "lv_ellipsoid_wall.vtp", out, "--tags-array", "tag").code == 0
    import meshio  # noqa: F401  (the written file names the tags as asked)
    back = read_mesh(out, tags_array="tag")
    assert back.tags_source == "tag"


def test_output_is_atomic_and_never_overwrites_input(cli, tmp_path):
    src = tmp_path / "in.vtp"
    src.write_bytes((DATA / "lv_ellipsoid_wall.vtp").read_bytes())
    r = cli("convert", src, src)
    assert r.code == 2 and "overwrite an input" in r.err
    assert cli("convert", src, src, "--force").code == 0
    assert read_mesh(src).n_cells == read_mesh(DATA / "lv_ellipsoid_wall.vtp").n_cells
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_identical_input_gives_byte_identical_output(cli, tmp_path):
    out = tmp_path / "w.vtu"
    assert cli("convert", DATA / "lv_ellipsoid_wall.mesh", out).code == 0
    first = out.read_bytes()
    out.unlink()
    assert cli("convert", DATA / "lv_ellipsoid_wall.mesh", out).code == 0
    assert out.read_bytes() == first
    assert b"cardiomesh_provenance" in first


@settings(max_examples=15, deadline=None)
@given(tags=st.lists(st.integers(1, 10_000), min_size=80, max_size=80),
       ext=st.sampled_from([".vtp", ".msh", ".mesh", ".inp", ".xdmf", ".pts"]))
def test_tags_survive_any_format(tmp_path_factory, tags, ext):
    p, f = icosphere(3.0, 1)
    s = Surface(p, f, np.array(tags, np.int32))
    out = tmp_path_factory.mktemp("h") / f"s{ext}"
    write_mesh(s, out)
    r = read_mesh(out)
    for a, b in zip(canon(r.triangles, r.tags), canon(s.triangles, s.tags)):
        assert np.array_equal(a, b)
