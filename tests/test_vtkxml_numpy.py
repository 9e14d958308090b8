"""The numpy reader and writer of VTK XML (cardiomesh_cli.io.vtkxml, issue 16) against
the real clients: what it reads is what VTK's reader gives (every array, its dtype, the
tags, tag names and provenance in the field data) for every layout VTK, pyvista and
meshio write that it takes on (appended raw or base64, inline base64, zlib or none,
32- or 64-bit headers), and it leaves the others to VTK; what it writes, VTK, meshio and
pyvista read back equal to the mesh, array for array as the VTK writer's file; a damaged
file never gives anything but exit 0 or exit 2 with one error line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cardiomesh_cli.io import read_mesh, vtkio, vtkxml, write_mesh
from cardiomesh_cli.mesh import Surface, VolumeMesh

SAMPLES = ["lv_ellipsoid_wall.vtp", "biv_wall.vtp", "whole_heart_template.vtp", "lv_ellipsoid_tets.vtu",
           "biv_tets.vtu"]


def _vtk_read(path, monkeypatch):
    """What the VTK path reads (the numpy reader switched off)."""
    with monkeypatch.context() as m:
        m.setattr(vtkxml, "read", lambda path: None)
        return vtkio.read_vtk(Path(path))


def _same_raw(a, b):
    """Two meshio-like meshes hold the same arrays, with the same dtypes."""
    assert a.points.dtype == b.points.dtype and np.array_equal(a.points, b.points)
    assert [c.type for c in a.cells] == [c.type for c in b.cells]
    for x, y in zip(a.cells, b.cells):
        assert np.array_equal(np.asarray(x.data), np.asarray(y.data))
    assert list(a.point_data) == list(b.point_data)
    for k in a.point_data:
        assert a.point_data[k].dtype == b.point_data[k].dtype and np.array_equal(a.point_data[k], b.point_data[k]), k
    assert list(a.cell_data) == list(b.cell_data)
    for k in a.cell_data:
        for x, y in zip(a.cell_data[k], b.cell_data[k]):
            assert x.dtype == y.dtype and np.array_equal(x, y), k
    assert set(a.field_data) == set(b.field_data)
    for k, v in a.field_data.items():
        w = b.field_data[k]
        assert (v == w) if isinstance(v, str) else np.array_equal(v, w), k


def _surface():
    rng = np.random.default_rng(3)
    n = 60
    pts = rng.normal(size=(n, 3))
    tris = rng.integers(0, n, size=(90, 3))
    s = Surface(pts, tris, tags=rng.integers(1, 5, 90).astype(np.int32))
    s.point_data["f32"] = rng.normal(size=n).astype(np.float32)
    s.point_data["vec"] = rng.normal(size=(n, 3))
    s.point_data["ids"] = np.arange(n, dtype=np.int64)
    s.cell_data["u8"] = rng.integers(0, 255, 90).astype(np.uint8)
    s.cell_data["t9"] = rng.normal(size=(90, 9))
    return s


def _vtk_writer_variants():
    for mode in ("Appended", "Binary", "Ascii"):
        for encode in (False, True):
            if mode != "Appended" and encode:
                continue
            for header in ("UInt32", "UInt64"):
                for comp in ("None", "ZLib", "LZ4"):
                    yield mode, encode, header, comp


@pytest.mark.parametrize("kind", ["vtp", "vtu"])
def test_every_vtk_layout_reads_as_vtk_reads_it(tmp_path, monkeypatch, kind):
    """VTK writes the mesh in every data mode, encoding, header type and compressor; the
    numpy reader takes the binary ones (LZ4 and text go to VTK) and gives VTK's arrays."""
    from vtkmodules.vtkIOXML import (vtkXMLPolyDataReader, vtkXMLPolyDataWriter, vtkXMLUnstructuredGridReader,
                                     vtkXMLUnstructuredGridWriter)

    mesh = _surface() if kind == "vtp" else read_mesh(DATA / "lv_ellipsoid_tets.vtu")
    ours = tmp_path / f"ours.{kind}"
    write_mesh(mesh, ours, provenance={"command": "test", "v": 1})
    r = (vtkXMLPolyDataReader if kind == "vtp" else vtkXMLUnstructuredGridReader)()
    r.SetFileName(str(ours))
    r.Update()
    data = r.GetOutput()
    taken = 0
    for mode, encode, header, comp in _vtk_writer_variants():
        w = (vtkXMLPolyDataWriter if kind == "vtp" else vtkXMLUnstructuredGridWriter)()
        w.SetInputData(data)
        getattr(w, f"SetDataModeTo{mode}")()
        w.SetEncodeAppendedData(encode)
        getattr(w, f"SetHeaderTypeTo{header}")()
        getattr(w, f"SetCompressorTypeTo{comp}")()
        path = tmp_path / f"{mode}-{encode}-{header}-{comp}.{kind}"
        w.SetFileName(str(path))
        assert w.Write()
        lite = vtkxml.read(path)
        if lite is None:
            # text with Float32 arrays and LZ4 go to VTK; everything binary is read here
            assert mode == "Ascii" or comp == "LZ4", path.name
            continue
        taken += 1
        _same_raw(lite, _vtk_read(path, monkeypatch))
    assert taken >= 12


def test_meshio_and_pyvista_files_read_as_vtk_reads_them(tmp_path, monkeypatch):
    import meshio
    import pyvista as pv

    src = read_mesh(DATA / "lv_ellipsoid_tets.vtu")
    m = meshio.Mesh(src.points, [("tetra", src.cells), ("triangle", src.faces)],
                    point_data={"x": src.points[:, 0].copy()},
                    cell_data={"CellEntityIds": [src.volume_tags, src.face_tags]})
    paths = []
    for binary in (True, False):
        for compression in ("zlib", None):
            p = tmp_path / f"meshio-{binary}-{compression}.vtu"
            meshio.write(p, m, binary=binary, compression=compression)
            paths.append(p)
    surf = pv.read(DATA / "biv_wall.vtp")
    for binary in (True, False):
        for compression in ("zlib", None):
            p = tmp_path / f"pyvista-{binary}-{compression}.vtp"
            surf.save(p, binary=binary, compression=compression)
            paths.append(p)
    for p in paths:
        lite = vtkxml.read(p)
        if "True" in p.name:
            assert lite is not None, p.name  # the binary ones never need VTK
        if lite is not None:
            _same_raw(lite, _vtk_read(p, monkeypatch))


@pytest.mark.parametrize("name", SAMPLES)
def test_samples_written_by_numpy_equal_the_vtk_writers_file(tmp_path, monkeypatch, name):
    """Each sample written by the numpy writer and by VTK's writer (the old path): VTK
    reads both to the same arrays, dtypes, tags, tag names and provenance; the numpy
    reader reads ours the same; cardiomesh reads the same mesh back."""
    mesh = read_mesh(DATA / name)
    ext = Path(name).suffix
    ours, theirs = tmp_path / f"ours{ext}", tmp_path / f"vtk{ext}"
    prov = {"command": "cardiomesh test", "inputs": [name], "text": "<&\"\n'>"}
    write_mesh(mesh, ours, provenance=prov)
    with monkeypatch.context() as m:
        m.setattr(vtkxml, "writable", lambda mesh, path: False)
        write_mesh(mesh, theirs, provenance=prov)
    a, b = _vtk_read(ours, monkeypatch), _vtk_read(theirs, monkeypatch)
    _same_raw(a, b)
    _same_raw(vtkxml.read(ours), a)
    back = read_mesh(ours)
    assert type(back) is type(mesh) and np.array_equal(back.points, mesh.points)
    assert back.field_data == read_mesh(theirs).field_data
    assert "cardiomesh_provenance" in back.field_data
    # the same mesh gives the same bytes
    again = tmp_path / f"again{ext}"
    write_mesh(mesh, again, provenance=prov)
    assert again.read_bytes() == ours.read_bytes()


@pytest.mark.parametrize("name", SAMPLES)
def test_meshio_and_pyvista_read_what_numpy_writes(tmp_path, name):
    import meshio
    import pyvista as pv

    mesh = read_mesh(DATA / name)
    out = tmp_path / ("o" + Path(name).suffix)
    write_mesh(mesh, out, provenance={"command": "t"})
    as_vtu = tmp_path / "o.vtu"  # meshio 5.3 has no VTP reader: the surface as VTU
    if out != as_vtu:
        write_mesh(mesh, as_vtu, provenance={"command": "t"})
    m = meshio.read(as_vtu)
    g = pv.read(out)
    assert np.array_equal(m.points, mesh.points) and np.array_equal(np.asarray(g.points), mesh.points)
    tags = np.concatenate(m.cell_data["CellEntityIds"])
    if isinstance(mesh, VolumeMesh):
        by_type = {c.type: c.data for c in m.cells}
        assert np.array_equal(by_type["tetra"], mesh.cells) and np.array_equal(by_type["triangle"], mesh.faces)
        assert np.array_equal(tags, np.concatenate([mesh.volume_tags, mesh.face_tags]))
        assert np.array_equal(g.cells_dict[10], mesh.cells)
    else:
        assert [c.type for c in m.cells] == ["triangle"] and np.array_equal(m.cells[0].data, mesh.triangles)
        assert np.array_equal(tags, mesh.tags)
        assert np.array_equal(np.asarray(g.faces).reshape(-1, 4)[:, 1:], mesh.triangles)
    assert np.array_equal(np.asarray(g.cell_data["CellEntityIds"]), tags)
    text = bytes(np.asarray(g.field_data["cardiomesh_provenance"], np.uint8)).decode()
    assert json.loads(text) == {"command": "t"}
    for k, v in mesh.point_data.items():
        assert np.array_equal(m.point_data[k], v) and np.array_equal(np.asarray(g.point_data[k]), v)


_DTYPES = [np.float32, np.float64, np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.int64, np.uint64]


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(3, 40), m=st.integers(1, 60), seed=st.integers(0, 2 ** 16),
       dtypes=st.lists(st.sampled_from(_DTYPES), min_size=0, max_size=4),
       ncomp=st.sampled_from([1, 2, 3, 6]), volume=st.booleans())
def test_random_meshes_round_trip_as_vtk_reads_them(tmp_path_factory, monkeypatch, n, m, seed, dtypes, ncomp, volume):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-3, 4)
    if volume:
        mesh = VolumeMesh(pts, rng.integers(0, n, (m, 4)), "tetra", rng.integers(-5, 5, m),
                          rng.integers(0, n, (m // 2, 3)), rng.integers(0, 9, m // 2))
    else:
        mesh = Surface(pts, rng.integers(0, n, (m, 3)), rng.integers(-5, 5, m).astype(np.int32))
    for i, dt in enumerate(dtypes):
        shape = (n,) if ncomp == 1 else (n, ncomp)
        mesh.point_data[f"p{i}"] = (rng.normal(size=shape) * 100).astype(dt)
        cshape = (mesh.n_cells,) if ncomp == 1 else (mesh.n_cells, ncomp)
        mesh.cell_data[f"c{i}"] = (rng.normal(size=cshape) * 100).astype(dt)
        if volume:
            mesh.face_data[f"c{i}"] = (rng.normal(size=(mesh.n_faces,) + cshape[1:]) * 100).astype(dt)
    path = tmp_path_factory.mktemp("rt") / ("m.vtu" if volume else "m.vtp")
    write_mesh(mesh, path, provenance={"seed": seed})
    lite = vtkxml.read(path)
    assert lite is not None
    _same_raw(lite, _vtk_read(path, monkeypatch))


@settings(max_examples=200)
@given(data=st.binary(max_size=400), cut=st.integers(0, 10 ** 6))
def test_the_reader_never_raises(tmp_path_factory, data, cut):
    """Whatever the bytes, :func:`vtkxml.read` gives a mesh or None (VTK then judges)."""
    good = (DATA / "lv_ellipsoid_wall.vtp").read_bytes()
    folder = tmp_path_factory.mktemp("bytes")
    for i, blob in enumerate((data, good[:cut % len(good)] + data, good[:cut % len(good)])):
        p = folder / f"f{i}.vtp"
        p.write_bytes(blob)
        out = vtkxml.read(p)
        assert out is None or len(out.points) > 0


def _damaged(draw_bytes, good: bytes, how: str, at: int, value: int):
    at %= len(good)
    if how == "truncate":
        return good[:at]
    if how == "flip":
        return good[:at] + bytes([good[at] ^ (1 + value % 255)]) + good[at + 1:]
    if how == "overwrite":
        return good[:at] + draw_bytes + good[at + len(draw_bytes):]
    # an attribute of the XML header given another number
    import re

    head_end = good.find(b"<AppendedData")
    nums = [m for m in re.finditer(rb'(NumberOf\w+|offset|NumberOfComponents)="(\d+)"', good[:head_end])]
    if not nums:
        return good
    m = nums[at % len(nums)]
    new = str([0, 1, value, -value, 2 ** 31, 2 ** 63][value % 6]).encode()
    return good[:m.start(2)] + new + good[m.end(2):]


@settings(max_examples=20, suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None)
@given(name=st.sampled_from(["lv_ellipsoid_wall.vtp", "lv_ellipsoid_tets.vtu"]),
       how=st.sampled_from(["truncate", "flip", "overwrite", "attribute"]),
       at=st.integers(0, 10 ** 7), value=st.integers(0, 10 ** 6), junk=st.binary(min_size=1, max_size=64))
def test_a_damaged_file_exits_2_with_one_error_line(tmp_path_factory, name, how, at, value, junk):
    good = (DATA / name).read_bytes()
    folder = tmp_path_factory.mktemp("damaged")
    src = folder / ("in" + Path(name).suffix)
    src.write_bytes(_damaged(junk, good, how, at, value))
    r = subprocess.run([sys.executable, "-m", "cardiomesh_cli", "convert", str(src), str(folder / "out.vtu"), "-q"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode in (0, 2), r.stderr
    assert "Traceback" not in r.stderr
    if r.returncode == 2:
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr


def test_threaded_zlib_gives_the_bytes_of_one_thread_and_reads_back(tmp_path, monkeypatch):
    """Arrays of many zlib blocks are compressed and decompressed on threads: the file is
    byte for byte the one-thread file, VTK reads it equal, and a damaged block in the
    threaded path still leaves the file to VTK (None), never an exception."""
    rng = np.random.default_rng(5)
    n = 120_000  # points: 2.9 MB of coordinates, ~88 blocks of 32 KiB
    s = Surface(rng.normal(size=(n, 3)), rng.integers(0, n, (2 * n, 3)), np.arange(2 * n, dtype=np.int32) % 7)
    s.point_data["smooth"] = np.sin(np.arange(n) / 100.0)  # compresses: stays zlib level 1
    assert len(np.ascontiguousarray(s.points).tobytes()) // vtkxml.BLOCK > vtkxml.THREADED_BLOCKS
    one, many = tmp_path / "one.vtp", tmp_path / "many.vtp"
    monkeypatch.setenv("CARDIOMESH_THREADS", "1")
    write_mesh(s, one, provenance={"k": 1})
    monkeypatch.setenv("CARDIOMESH_THREADS", "2")
    write_mesh(s, many, provenance={"k": 1})
    assert one.read_bytes() == many.read_bytes()
    lite = vtkxml.read(many)
    assert lite is not None
    _same_raw(lite, _vtk_read(many, monkeypatch))
    blob = bytearray(many.read_bytes())
    at = blob.find(b"<AppendedData")
    blob[at + 400_000] ^= 0xFF  # inside a compressed block of the connectivity or points
    bad = tmp_path / "bad.vtp"
    bad.write_bytes(bytes(blob))
    # every zlib stream carries its Adler-32: a flipped byte is detected, never read as data
    assert vtkxml.read(bad) is None
