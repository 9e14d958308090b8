"""What cardiomesh writes, read back by the clients users hand it to — meshio 5.3.5 and
pyvista/VTK, not cardiomesh's own reader: counts, tags, arrays (where the format holds
them), provenance, tag names; the tags-array rule; openCARP fibres."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from cardiomesh_cli.io import write_mesh
from cardiomesh_cli.io.tagnames import TAG_NAMES_KEY
from cardiomesh_cli.mesh import Surface, VolumeMesh

NAMES = {5: "BASE", 6: "ENDO", 7: "EPI", 8: "MYOCARDIUM"}
SURFACE_FORMATS = [".vtp", ".vtu", ".vtk", ".msh", ".mesh", ".xdmf", ".inp", ".pts"]
VOLUME_FORMATS = [".vtu", ".vtk", ".msh", ".mesh", ".xdmf", ".inp", ".pts"]
#: formats holding point and cell arrays
ARRAY_FORMATS = {".vtp", ".vtu", ".vtk", ".xdmf"}
#: meshio 5.3.5 has no VTP reader and reads no legacy POLYDATA; openCARP is not a meshio format
MESHIO_SKIP_SURFACE = {".vtp", ".vtk", ".pts"}
MESHIO_SKIP_VOLUME = {".pts"}


@pytest.fixture(scope="module")
def surface() -> Surface:
    from cardiomesh_cli.samples import generate

    s = generate("lv-wall", size=4)
    s.point_data["h"] = np.linspace(0.5, 1.5, s.n_points)
    s.cell_data["q"] = np.linspace(0.0, 1.0, s.n_cells)
    s.field_data[TAG_NAMES_KEY] = {t: NAMES[t] for t in (5, 6, 7)}
    return s


@pytest.fixture(scope="module")
def volume(surface) -> VolumeMesh:
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    m, _, _ = tetmesh(Surface(surface.points, surface.triangles, surface.tags), size=4.0)
    assert set(np.unique(m.volume_tags)) == {8} and set(np.unique(m.face_tags)) == {5, 6, 7}
    m.point_data["h"] = m.points[:, 0].copy()
    c = m.points[m.cells].mean(1)
    fib = np.cross(c / np.linalg.norm(c, axis=1, keepdims=True), [1.0, 0.0, 0.0])
    m.cell_data["fibers"] = fib / np.linalg.norm(fib, axis=1, keepdims=True)
    m.cell_data["q"] = np.arange(m.n_cells, dtype=np.float64)
    m.field_data[TAG_NAMES_KEY] = dict(NAMES)
    return m


def _counts(cells_and_tags) -> dict:
    """{(cell type, tag): count} from [(type, tags), ...]."""
    out: dict = {}
    for kind, tags in cells_and_tags:
        u, c = np.unique(np.asarray(tags).reshape(-1), return_counts=True)
        for t, n in zip(u.tolist(), c.tolist()):
            out[(kind, int(t))] = out.get((kind, int(t)), 0) + n
    return out


def _expected(mesh) -> dict:
    if isinstance(mesh, Surface):
        return _counts([("triangle", mesh.tags)])
    return _counts([("tetra", mesh.volume_tags), ("triangle", mesh.face_tags)])


def _meshio_files(path):
    return [path, path.with_name(path.stem + "_facets.xdmf")] if path.suffix == ".xdmf" else [path]


def _meshio_read(path):
    """meshio's view: [(type, tags)], point arrays, cell arrays {name: concatenated}, field data."""
    import meshio

    blocks, point_data, cell_data, field = [], {}, {}, {}
    for p in _meshio_files(path):
        if not p.exists():
            continue
        m = meshio.read(p)
        field.update(m.field_data)
        field.setdefault("_n_points", len(m.points))
        point_data.update(m.point_data)
        if path.suffix == ".inp":
            tags = [np.zeros(len(b.data), int) for b in m.cells]
            for k, per in m.cell_sets.items():
                mt = re.match(r"TAG_(\d+)$", k)
                for i, ids in enumerate(per):
                    if mt and ids is not None and len(ids):
                        tags[i][ids] = int(mt.group(1))
            field.update({k: v for k, v in m.cell_sets.items()})
        else:
            key = {".msh": "gmsh:physical", ".mesh": "medit:ref"}.get(path.suffix, "CellEntityIds")
            tags = m.cell_data[key]
        blocks += [(b.type, t) for b, t in zip(m.cells, tags)]
        for k, per in m.cell_data.items():
            for b, v in zip(m.cells, per):
                cell_data.setdefault((b.type, k), []).append(np.asarray(v))
    return blocks, point_data, {k: np.concatenate(v) for k, v in cell_data.items()}, field


def _pyvista_read(path):
    """pyvista's view: pv.read for VTK formats, VTK's XDMF reader wrapped by pyvista
    (pyvista 0.49's XdmfReader fails on files without time steps: pyvista#7801),
    pv.read_meshio for the rest (pv.read takes .inp for AVS UCD)."""
    import pyvista as pv

    if path.suffix in (".vtp", ".vtu", ".vtk"):
        return [pv.read(path)]
    if path.suffix == ".xdmf":
        from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

        out = []
        for p in _meshio_files(path):
            if p.exists():
                r = vtkXdmfReader()
                r.SetFileName(str(p))
                r.Update()
                out.append(pv.wrap(r.GetOutputDataObject(0)))
        return out
    return [pv.read_meshio(path)]


def _pyvista_counts(grids, tag_key) -> dict:
    import pyvista as pv

    pairs = []
    names = {pv.CellType.TETRA: "tetra", pv.CellType.TRIANGLE: "triangle"}
    for g in grids:
        tags = np.asarray(g.cell_data[tag_key])
        types = np.asarray(g.cast_to_unstructured_grid().celltypes if isinstance(g, pv.PolyData) else g.celltypes)
        for ct, name in names.items():
            sel = types == ct
            if sel.any():
                pairs.append((name, tags[sel]))
    return _counts(pairs)


def _write(mesh, path):
    from cardiomesh_cli.provenance import record

    write_mesh(mesh, path, provenance=record([], {"test": "clients"}))


def _check_meshio(mesh, path):
    blocks, point_data, cell_data, field = _meshio_read(path)
    assert _counts(blocks) == _expected(mesh), path.name
    assert field.pop("_n_points") == mesh.n_points
    if path.suffix in ARRAY_FORMATS:
        assert np.allclose(point_data["h"], mesh.point_data["h"])
        main = "triangle" if isinstance(mesh, Surface) else "tetra"
        for k, v in mesh.cell_data.items():
            got = cell_data[(main, k)]
            # cell order is kept by these formats
            assert np.allclose(got.reshape(v.shape), v), k
    return field


@pytest.mark.parametrize("ext", SURFACE_FORMATS)
def test_surface_reads_in_meshio_and_pyvista(tmp_path, surface, ext):
    out = tmp_path / f"s{ext}"
    _write(surface, out)
    if ext not in MESHIO_SKIP_SURFACE:
        field = _check_meshio(surface, out)
        if ext in (".msh", ".xdmf"):  # names in meshio's {name: [tag, dim]}
            assert {k: [int(x) for x in v] for k, v in field.items() if k in NAMES.values()} == \
                {NAMES[t]: [t, 2] for t in (5, 6, 7)}
    if ext == ".pts":
        return  # openCARP: no pyvista/meshio reader; its text format is checked below
    key = {".msh": "gmsh:physical", ".mesh": "medit:ref", ".inp": None}.get(ext, "CellEntityIds")
    grids = _pyvista_read(out)
    assert sum(g.n_points for g in grids[:1]) == surface.n_points
    if key is not None:
        assert _pyvista_counts(grids, key) == _expected(surface)
    else:
        assert sum(g.n_cells for g in grids) == surface.n_cells
    if ext in ARRAY_FORMATS:
        g = grids[0]
        assert np.allclose(g.point_data["h"], surface.point_data["h"])
        assert np.allclose(g.cell_data["q"][:surface.n_cells], surface.cell_data["q"])


@pytest.mark.parametrize("ext", VOLUME_FORMATS)
def test_volume_reads_in_meshio_and_pyvista(tmp_path, volume, ext):
    out = tmp_path / f"v{ext}"
    _write(volume, out)
    if ext not in MESHIO_SKIP_VOLUME:
        field = _check_meshio(volume, out)
        if ext in (".msh", ".xdmf"):
            assert {k: [int(x) for x in v] for k, v in field.items() if k in NAMES.values()} == \
                {n: [t, 3 if t == 8 else 2] for t, n in NAMES.items()}
        if ext == ".inp":  # named sets beside TAG_<id>, with the same elements
            for t, n in NAMES.items():
                assert all(np.array_equal(a, b) for a, b in zip(field[n], field[f"TAG_{t}"]))
    if ext == ".pts":
        return
    key = {".msh": "gmsh:physical", ".mesh": "medit:ref", ".inp": None}.get(ext, "CellEntityIds")
    grids = _pyvista_read(out)
    assert grids[0].n_points == volume.n_points
    if key is not None:
        assert _pyvista_counts(grids, key) == _expected(volume)
    else:
        assert sum(g.n_cells for g in grids) == volume.n_cells + volume.n_faces
    if ext in ARRAY_FORMATS:
        g = grids[0]
        assert np.allclose(g.point_data["h"], volume.point_data["h"])
        assert np.allclose(np.asarray(g.cell_data["fibers"])[:volume.n_cells], volume.cell_data["fibers"])


@pytest.mark.parametrize("ext", [".vtp", ".vtu", ".vtk"])
def test_vtk_provenance_reads_in_meshio_vtk_and_pyvista(tmp_path, surface, volume, ext):
    import meshio
    import pyvista as pv

    mesh = surface if ext == ".vtp" else volume
    out = tmp_path / f"p{ext}"
    _write(mesh, out)
    text = bytes(np.asarray(pv.read(out).field_data["cardiomesh_provenance"], np.uint8)).decode()
    assert json.loads(text)["test"] == "clients"
    if ext == ".vtu":  # meshio's legacy reader drops dataset field data (no error)
        m = meshio.read(out)
        assert json.loads(bytes(m.field_data["cardiomesh_provenance"].astype(np.uint8)).decode()) == json.loads(text)
        assert {k: [int(x) for x in v] for k, v in m.field_data.items() if k in NAMES.values()} == \
            {n: [t, 3 if t == 8 else 2] for t, n in NAMES.items()}
    from cardiomesh_cli.io import read_mesh

    r = read_mesh(out)
    assert json.loads(r.field_data["cardiomesh_provenance"]) == json.loads(text)
    assert r.field_data[TAG_NAMES_KEY] == {t: NAMES[t] for t in (NAMES if ext != ".vtp" else (5, 6, 7))}


def test_xdmf_files_and_provenance(tmp_path, volume):
    import h5py

    out = tmp_path / "v.xdmf"
    _write(volume, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.h5", "v.xdmf", "v_facets.h5", "v_facets.xdmf"]
    with h5py.File(tmp_path / "v.h5") as f:
        assert json.loads(f.attrs["cardiomesh_provenance"])["test"] == "clients"
        assert f["/Mesh/mesh/topology"].shape == (volume.n_cells, 4)
    text = out.read_text()
    assert 'Grid Name="mesh"' in text and 'TopologyType="Tetrahedron"' in text and 'Format="HDF"' in text
    assert 'Grid Name="mesh_facets"' in (tmp_path / "v_facets.xdmf").read_text()
    first = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    _write(volume, out)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == first  # deterministic bytes
    # a surface written over it leaves no stale facets behind
    _write(Surface(volume.points, volume.faces, volume.face_tags), out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.h5", "v.xdmf"]


def test_reads_dolfinx_style_xdmf(tmp_path, volume):
    """Several grids in one file, meshtags grids with an xi:include geometry (what
    DOLFINx's XDMFFile.write_mesh / write_meshtags produce)."""
    import h5py

    from cardiomesh_cli.io import read_mesh

    h5 = tmp_path / "d.h5"
    with h5py.File(h5, "w") as f:
        f["/Mesh/mesh/geometry"] = volume.points
        f["/Mesh/mesh/topology"] = volume.cells[::-1]  # another cell order than the tags below
        f["/MeshTags/ct/topology"] = volume.cells
        f["/MeshTags/ct/Values"] = volume.volume_tags
        f["/MeshTags/ft/topology"] = volume.faces[:, ::-1]
        f["/MeshTags/ft/Values"] = volume.face_tags
    n, c, fc = volume.n_points, volume.n_cells, volume.n_faces
    inc = '<xi:include xpointer="xpointer(/Xdmf/Domain/Grid[@GridType=\'Uniform\'][1]/Geometry)" />'
    (tmp_path / "d.xdmf").write_text(f'''<?xml version="1.0"?>
<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude"><Domain>
<Grid Name="mesh" GridType="Uniform">
 <Topology TopologyType="Tetrahedron" NumberOfElements="{c}" NodesPerElement="4">
  <DataItem Dimensions="{c} 4" NumberType="Int" Format="HDF">d.h5:/Mesh/mesh/topology</DataItem></Topology>
 <Geometry GeometryType="XYZ"><DataItem Dimensions="{n} 3" Format="HDF">d.h5:/Mesh/mesh/geometry</DataItem></Geometry>
</Grid>
<Grid Name="ct" GridType="Uniform">{inc}
 <Topology TopologyType="Tetrahedron" NumberOfElements="{c}" NodesPerElement="4">
  <DataItem Dimensions="{c} 4" NumberType="Int" Format="HDF">d.h5:/MeshTags/ct/topology</DataItem></Topology>
 <Attribute Name="ct" AttributeType="Scalar" Center="Cell">
  <DataItem Dimensions="{c}" NumberType="Int" Format="HDF">d.h5:/MeshTags/ct/Values</DataItem></Attribute>
</Grid>
<Grid Name="ft" GridType="Uniform">{inc}
 <Topology TopologyType="Triangle" NumberOfElements="{fc}" NodesPerElement="3">
  <DataItem Dimensions="{fc} 3" NumberType="Int" Format="HDF">d.h5:/MeshTags/ft/topology</DataItem></Topology>
 <Attribute Name="ft" AttributeType="Scalar" Center="Cell">
  <DataItem Dimensions="{fc}" NumberType="Int" Format="HDF">d.h5:/MeshTags/ft/Values</DataItem></Attribute>
</Grid>
</Domain></Xdmf>
''')
    r = read_mesh(tmp_path / "d.xdmf")
    assert isinstance(r, VolumeMesh) and r.n_cells == c and r.n_faces == fc
    assert np.array_equal(r.cells, volume.cells[::-1])
    assert np.array_equal(r.volume_tags, volume.volume_tags[::-1])
    assert np.array_equal(r.face_tags, volume.face_tags)


# ---------------------------------------------------------------- tags-array rule


@pytest.mark.parametrize("ext", [".vtp", ".vtu", ".vtk", ".xdmf"])
def test_outputs_write_cellentityids_whatever_the_input_array(cli, tmp_path, surface, ext):
    import meshio
    import pyvista as pv

    src = tmp_path / "in.vtp"
    g = pv.PolyData(surface.points, np.hstack([np.full((surface.n_cells, 1), 3), surface.triangles]).ravel())
    g.cell_data["tag"] = surface.tags
    g.save(src)
    out = tmp_path / f"out{ext}"
    assert cli("convert", src, out).code == 0
    arrays = list(pv.read(out).cell_data) if ext != ".xdmf" else list(meshio.read(out).cell_data)
    assert "CellEntityIds" in arrays and "tag" not in arrays
    out2 = tmp_path / f"named{ext}"
    assert cli("convert", out, out2, "--tags-array", "regions").code == 2  # no such input array
    assert cli("convert", src, out2, "--tags-array", "tag").code == 0  # names the array read and written
    arrays = list(pv.read(out2).cell_data) if ext != ".xdmf" else list(meshio.read(out2).cell_data)
    assert "tag" in arrays and "CellEntityIds" not in arrays


# ---------------------------------------------------------------- tag names end to end


def _gmsh_names(path) -> dict:
    import meshio

    return {int(v[0]): k for k, v in meshio.read(path).field_data.items()}


def test_names_survive_msh_vtu_msh_xdmf_inp(cli, tmp_path, volume):
    m = volume.copy()
    m.field_data.pop(TAG_NAMES_KEY)
    src = tmp_path / "lv.vtu"
    write_mesh(m, src)
    msh = tmp_path / "lv.msh"
    assert cli("convert", src, msh, "--tag-names", "5=BASE,6=ENDO,7=EPI,8=MYOCARDIUM").code == 0
    assert _gmsh_names(msh) == NAMES
    assert json.loads((tmp_path / "lv.msh.json").read_text())["tag_names"] == {str(t): n for t, n in NAMES.items()}
    for step, ext in enumerate([".vtu", ".msh", ".xdmf", ".msh", ".inp", ".msh"]):
        nxt = tmp_path / f"s{step}{ext}"
        assert cli("convert", msh if step == 0 else prev, nxt).code == 0  # noqa: F821
        prev = nxt
        info = cli("info", nxt, "--json", "--skip-self-intersections").json()
        assert info["tag_names"] == {str(t): n for t, n in NAMES.items()}, nxt.name
        assert {r["tag"]: r.get("name") for r in info["tags"] + info["volume_tags"]} == NAMES
        if ext == ".msh":
            assert _gmsh_names(nxt) == NAMES


def test_tag_options_accept_names_and_option_overrides(cli, tmp_path, volume):
    src = tmp_path / "lv.msh"
    write_mesh(volume, src)
    out = tmp_path / "endo.vtp"
    assert cli("extract", src, "--tags", "ENDO", "-o", out).code == 0
    from cardiomesh_cli.io import read_mesh

    endo = read_mesh(out)
    assert set(np.unique(endo.tags)) == {6} and endo.field_data[TAG_NAMES_KEY] == {6: "ENDO"}
    assert endo.n_cells == int((volume.face_tags == 6).sum())
    assert cli("extract", src, "--tags", "endo", "-o", tmp_path / "e2.vtp").code == 0  # case-insensitive
    r = cli("extract", src, "--tags", "APEX", "-o", tmp_path / "e3.vtp")
    assert r.code == 2 and "APEX" in r.err and "ENDO=6" in r.err
    # --tag-names wins over the file's names, before or after the command
    out4 = tmp_path / "e4.vtp"
    assert cli("--tag-names", "6=LV_ENDO", "extract", src, "--tags", "LV_ENDO", "-o", out4).code == 0
    assert read_mesh(out4).field_data[TAG_NAMES_KEY] == {6: "LV_ENDO"}
    r = cli("info", src, "--tag-names", "5=EPI", "--json")
    assert r.code == 2 and "EPI" in r.err  # two tags one name
    for bad in ("5", "x=BASE", "5=", "5=12", "5=A,5=B"):
        r = cli("info", src, "--tag-names", bad)
        assert r.code == 2 and r.err.count("error:") == 1, bad


def test_unnamed_tags_write_no_names(cli, tmp_path, volume):
    m = volume.copy()
    m.field_data.pop(TAG_NAMES_KEY)
    src = tmp_path / "u.vtu"
    write_mesh(m, src)
    for ext in (".msh", ".vtu", ".inp", ".xdmf"):
        out = tmp_path / f"o{ext}"
        assert cli("convert", src, out).code == 0
        assert "tag_names" not in json.loads((tmp_path / f"o{ext}.json").read_text())
        info = cli("info", out, "--json", "--skip-self-intersections").json()
        assert info["tag_names"] == {} and all("name" not in r for r in info["tags"])
    assert "$PhysicalNames" not in (tmp_path / "o.msh").read_text()
    assert re.findall(r"ELSET=(\w+)", (tmp_path / "o.inp").read_text()) == ["TAG_8", "TAG_5", "TAG_6", "TAG_7"]


# ---------------------------------------------------------------- openCARP fibres


@pytest.mark.parametrize("names", [("fibers", "sheets"), ("fibre", "sheet")])
def test_carp_lon_round_trip(tmp_path, volume, names):
    from cardiomesh_cli.io import read_mesh

    m = volume.copy()
    fib = m.cell_data.pop("fibers")
    sheet = np.cross(fib, [0.0, 0.0, 1.0])
    sheet /= np.linalg.norm(sheet, axis=1, keepdims=True)
    m.cell_data = {names[0]: fib, names[1]: sheet}
    out = tmp_path / "h.pts"
    write_mesh(m, out)
    lines = (tmp_path / "h.lon").read_text().splitlines()
    assert lines[0] == "2" and len(lines) == m.n_cells + 1 and len(lines[1].split()) == 6
    r = read_mesh(out)
    assert np.allclose(r.cell_data["fibers"], fib, atol=1e-8)
    assert np.allclose(r.cell_data["sheets"], sheet, atol=1e-8)
    assert np.array_equal(r.volume_tags, m.volume_tags) and np.array_equal(r.face_tags, m.face_tags)
