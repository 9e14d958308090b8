"""XDMF 3 with HDF5 heavy data, in the layout DOLFINx and meshio both read.

A volume mesh ``OUT.xdmf`` is written as four files::

    OUT.xdmf         one Uniform grid "mesh": geometry, cells (tetrahedra or
                     hexahedra), cell attribute CellEntityIds (the tags; first
                     attribute), then the point and cell arrays
    OUT_facets.xdmf  one Uniform grid "mesh_facets": the same geometry (a
                     reference into OUT.h5), the boundary faces, attribute
                     CellEntityIds (the face tags), then the face arrays
    OUT.h5           its heavy data: /Mesh/mesh/{geometry,topology},
                     /MeshTags/mesh/values, /PointData/NAME, /CellData/NAME
    OUT_facets.h5    /MeshTags/mesh_facets/{topology,values}, /FacetData/NAME
                     (DOLFINx reads the .h5 named like the .xdmf it opens)

A surface is ``OUT.xdmf`` + ``OUT.h5`` only (grid "mesh": triangles and their tags).
One grid per file because meshio's XDMF reader reads exactly one grid; DOLFINx reads
the files as::

    with XDMFFile(comm, "OUT.xdmf", "r") as f:
        mesh = f.read_mesh(name="mesh")
        cell_tags = f.read_meshtags(mesh, name="mesh")
    mesh.topology.create_connectivity(mesh.topology.dim - 1, mesh.topology.dim)
    with XDMFFile(comm, "OUT_facets.xdmf", "r") as f:
        facet_tags = f.read_meshtags(mesh, name="mesh_facets")

Tag names are in each grid's ``Information`` element in meshio's form
(``<map key="BASE" dim="2">5</map>``); the provenance is the ``cardiomesh_provenance``
attribute of the HDF5 file's root group (and the sidecar ``OUT.json``).

The reader also reads XDMF written by DOLFINx (several grids in one file, meshtags
grids whose geometry is an ``xi:include``): the grid named ``mesh`` (else the first
with cells of the highest dimension) gives points and cells, every other grid with an
integer attribute gives tags for the cells or facets it lists.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import InputError

XDMF_TYPE = {"tetra": "Tetrahedron", "hexahedron": "Hexahedron", "triangle": "Triangle", "quad": "Quadrilateral"}
MESHIO_TYPE = {v.lower(): k for k, v in XDMF_TYPE.items()}
MESH_GRID = "mesh"
FACET_GRID = "mesh_facets"
PROVENANCE_ATTR = "cardiomesh_provenance"
_DIM = {"tetra": 3, "hexahedron": 3, "triangle": 2, "quad": 2}


def facets_path(path: Path) -> Path:
    return path.with_name(path.stem + "_facets.xdmf")


def h5_path(path: Path) -> Path:
    return path.with_suffix(".h5")


# ---------------------------------------------------------------- writing


def _number_type(a: np.ndarray) -> tuple[str, int]:
    k = a.dtype.kind
    if k == "f":
        return "Float", a.dtype.itemsize
    if k == "u":
        return "UInt", a.dtype.itemsize
    if k == "b":
        return "UChar", 1
    return "Int", a.dtype.itemsize


def _data_item(parent, h5name: str, dset: str, a: np.ndarray):
    nt, prec = _number_type(a)
    item = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, a.shape)), NumberType=nt,
                         Precision=str(prec), Format="HDF")
    item.text = f"{h5name}:{dset}"
    return item


def _attribute(grid, name: str, center: str, h5name: str, dset: str, a: np.ndarray):
    kind = "Scalar" if a.ndim == 1 or a.shape[1] == 1 else ("Vector" if a.shape[1] == 3 else
                                                           ("Tensor" if a.shape[1] == 9 else "Matrix"))
    att = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center=center)
    _data_item(att, h5name, dset, a)


def _information(grid, names_fd: dict[str, np.ndarray]):
    if not names_fd:
        return
    main = ET.Element("main")
    for name, (tag, dim) in names_fd.items():
        m = ET.SubElement(main, "map", key=name, dim=str(int(dim)))
        m.text = str(int(tag))
    info = ET.SubElement(grid, "Information", Name="Information", Value=str(len(names_fd)))
    info.text = ET.tostring(main, encoding="unicode")


def _xml_text(root) -> str:
    ET.indent(root, space="  ")
    return ('<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


def _grid(name: str):
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    return root, ET.SubElement(domain, "Grid", Name=name, GridType="Uniform")


def _geometry(grid, h5name: str, points: np.ndarray):
    geo = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
    _data_item(geo, h5name, f"/Mesh/{MESH_GRID}/geometry", points)


def _topology(grid, ctype: str, h5name: str, dset: str, conn: np.ndarray):
    topo = ET.SubElement(grid, "Topology", TopologyType=XDMF_TYPE[ctype], NumberOfElements=str(len(conn)),
                         NodesPerElement=str(conn.shape[1]))
    _data_item(topo, h5name, dset, conn)


def _safe(name: str) -> str:
    return name.replace("/", "_")


def write_xdmf(mesh, path: Path, *, tags_name: str = "CellEntityIds", with_tags: bool = True,
               provenance: str | None = None) -> list[Path]:
    """Write ``mesh`` (Surface or VolumeMesh) atomically; returns the files written."""
    import h5py

    from ..mesh import Surface
    from .common import atomic_write
    from .tagnames import get, to_field_data

    path = Path(path)
    h5 = h5_path(path)
    h5name = h5.name
    if isinstance(mesh, Surface):
        ctype, cells, ctags = "triangle", mesh.triangles, mesh.tags
        faces = None
        ftags = None
    else:
        ctype, cells, ctags = mesh.cell_type, mesh.cells, mesh.volume_tags
        faces = mesh.faces if mesh.n_faces else None
        ftags = mesh.face_tags
    tagged = with_tags and mesh.has_tags
    if tagged and ctags is None:
        ctags = np.zeros(len(cells), np.int32)
    if tagged and faces is not None and ftags is None:
        ftags = np.zeros(len(faces), np.int32)
    names_fd = to_field_data(mesh, get(mesh)) if tagged else {}
    cell_names = {k: v for k, v in names_fd.items() if v[1] == _DIM[ctype]}
    face_names = {k: v for k, v in names_fd.items() if v[1] != _DIM[ctype]}
    points = np.ascontiguousarray(mesh.points, np.float64)
    cells = np.ascontiguousarray(cells, np.int64)
    face_data = {} if isinstance(mesh, Surface) else mesh.face_data

    def write_h5(tmp):
        # track_times off (the h5py default) keeps the bytes identical for identical meshes
        with h5py.File(tmp, "w", track_order=True) as f:
            f.create_dataset(f"/Mesh/{MESH_GRID}/geometry", data=points)
            f.create_dataset(f"/Mesh/{MESH_GRID}/topology", data=cells)
            if tagged:
                f.create_dataset(f"/MeshTags/{MESH_GRID}/values", data=np.asarray(ctags, np.int32))
            for k, v in mesh.point_data.items():
                f.create_dataset(f"/PointData/{_safe(k)}", data=np.ascontiguousarray(v))
            for k, v in mesh.cell_data.items():
                f.create_dataset(f"/CellData/{_safe(k)}", data=np.ascontiguousarray(v))
            if provenance:
                f.attrs[PROVENANCE_ATTR] = provenance

    def write_facets_h5(tmp):
        with h5py.File(tmp, "w", track_order=True) as f:
            f.create_dataset(f"/MeshTags/{FACET_GRID}/topology", data=np.ascontiguousarray(faces, np.int64))
            if tagged:
                f.create_dataset(f"/MeshTags/{FACET_GRID}/values", data=np.asarray(ftags, np.int32))
            for k, v in face_data.items():
                f.create_dataset(f"/FacetData/{_safe(k)}", data=np.ascontiguousarray(v))
            if provenance:
                f.attrs[PROVENANCE_ATTR] = provenance

    root, grid = _grid(MESH_GRID)
    _geometry(grid, h5name, points)
    _topology(grid, ctype, h5name, f"/Mesh/{MESH_GRID}/topology", cells)
    if tagged:
        _attribute(grid, tags_name, "Cell", h5name, f"/MeshTags/{MESH_GRID}/values", np.asarray(ctags, np.int32))
    for k, v in mesh.point_data.items():
        _attribute(grid, k, "Node", h5name, f"/PointData/{_safe(k)}", np.asarray(v))
    for k, v in mesh.cell_data.items():
        _attribute(grid, k, "Cell", h5name, f"/CellData/{_safe(k)}", np.asarray(v))
    _information(grid, cell_names if faces is not None else names_fd)
    text = _xml_text(root)
    written = [path, h5]
    atomic_write(h5, write_h5)
    fpath = facets_path(path)
    if faces is not None:
        # DOLFINx's XDMFFile reads the heavy data from the .h5 named like the .xdmf, so the
        # facets have their own; the geometry is a reference into OUT.h5 (meshio, VTK)
        fh5 = h5_path(fpath)
        froot, fgrid = _grid(FACET_GRID)
        _geometry(fgrid, h5name, points)
        _topology(fgrid, mesh.face_type, fh5.name, f"/MeshTags/{FACET_GRID}/topology", faces)
        if tagged:
            _attribute(fgrid, tags_name, "Cell", fh5.name, f"/MeshTags/{FACET_GRID}/values", np.asarray(ftags, np.int32))
        for k, v in face_data.items():
            _attribute(fgrid, k, "Cell", fh5.name, f"/FacetData/{_safe(k)}", np.asarray(v))
        _information(fgrid, face_names)
        ftext = _xml_text(froot)
        atomic_write(fh5, write_facets_h5)
        atomic_write(fpath, lambda tmp: Path(tmp).write_text(ftext))
        written += [fpath, fh5]
    else:
        # stale facets files of an earlier volume mesh would be read back with this one
        for p in (fpath, h5_path(fpath)):
            try:
                os.unlink(p)
            except OSError:
                pass
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return written


# ---------------------------------------------------------------- reading


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.h5 = {}
        try:
            self.root = ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise InputError(f"unreadable XDMF file ({' '.join(str(exc).split())[:120]})", path) from None

    def close(self):
        for f in self.h5.values():
            f.close()

    def data(self, item) -> np.ndarray:
        fmt = item.get("Format", "XML")
        dims = [int(d) for d in (item.get("Dimensions") or "").split()]
        nt = item.get("NumberType") or item.get("DataType") or "Float"
        prec = int(item.get("Precision", "4"))
        dtype = {("Float", 4): np.float32, ("Float", 8): np.float64, ("Int", 4): np.int32,
                 ("Int", 8): np.int64, ("UInt", 4): np.uint32, ("UInt", 8): np.uint64,
                 ("Char", 1): np.int8, ("UChar", 1): np.uint8}.get((nt, prec), np.float64)
        text = (item.text or "").strip()
        if fmt == "XML":
            a = np.array(text.split(), dtype=dtype)
            return a.reshape(dims) if dims else a
        if fmt != "HDF":
            raise InputError(f"XDMF data format {fmt!r} is not supported (HDF or XML)", self.path)
        import h5py

        fname, _, dset = text.rpartition(":")
        full = self.path.parent / fname
        if fname not in self.h5:
            if not full.exists():
                raise InputError(f"the HDF5 file {fname} it refers to does not exist", self.path)
            try:
                self.h5[fname] = h5py.File(full, "r")
            except OSError as exc:
                raise InputError(f"unreadable HDF5 file ({exc})", full) from None
        try:
            return np.asarray(self.h5[fname][dset])
        except KeyError:
            raise InputError(f"no dataset {dset} in {fname}", self.path) from None

    def grids(self):
        domain = self.root.find("Domain")
        if domain is None:
            raise InputError("not an XDMF file (no Domain)", self.path)
        out = []
        for g in domain.iter("Grid"):
            if g.get("GridType", "Uniform") != "Uniform":
                continue
            topo = g.find("Topology")
            if topo is None:
                continue
            kind = (topo.get("TopologyType") or topo.get("Type") or "").lower()
            if kind == "mixed":
                raise _Mixed()
            if kind not in MESHIO_TYPE:
                continue
            item = topo.find("DataItem")
            conn = self.data(item).astype(np.int64)
            conn = conn.reshape(len(conn), -1) if conn.ndim != 2 else conn
            geo = g.find("Geometry")
            points = None
            if geo is not None and geo.find("DataItem") is not None:
                points = self.data(geo.find("DataItem")).astype(np.float64).reshape(-1, 3)
            atts = []
            for a in g.findall("Attribute"):
                if a.find("DataItem") is not None:
                    atts.append((a.get("Name"), a.get("Center", "Node"), self.data(a.find("DataItem"))))
            names = {}
            info = g.find("Information")
            if info is not None and info.text and info.text.strip().startswith("<"):
                try:
                    for m in ET.fromstring(info.text):
                        names[m.get("key")] = np.array([int(m.text), int(m.get("dim"))])
                except (ET.ParseError, TypeError, ValueError):
                    pass
            out.append(dict(name=g.get("Name"), type=MESHIO_TYPE[kind], conn=conn, points=points,
                            attributes=atts, names=names))
        return out

    def provenance(self) -> str | None:
        for f in self.h5.values():
            v = f.attrs.get(PROVENANCE_ATTR)
            if v is not None:
                return v.decode() if isinstance(v, bytes) else str(v)
        return None


class _Mixed(Exception):
    pass


def _match_rows(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """For each row, the index of the row of ``table`` with the same vertex set (-1 if none)."""
    a = np.sort(rows, axis=1)
    b = np.sort(table, axis=1)
    both = np.vstack([b, a])
    _, inv = np.unique(both, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    first = np.full(inv.max() + 1 if inv.size else 0, -1, np.int64)
    first[inv[:len(b)][::-1]] = np.arange(len(b))[::-1]
    return first[inv[len(b):]]


def read_xdmf(path: Path, tags_candidates=()):
    """Read cardiomesh's or DOLFINx's XDMF (and OUT_facets.xdmf beside it) into a meshio.Mesh."""
    import meshio

    path = Path(path)
    readers = [_Reader(path)]
    try:
        try:
            grids = readers[0].grids()
            fp = facets_path(path)
            if fp.exists() and fp != path:
                readers.append(_Reader(fp))
                grids += [dict(g, facets_file=True) for g in readers[1].grids()]
        except _Mixed:
            readers[0].close()
            return meshio.read(str(path), file_format="xdmf")  # meshio's own (older cardiomesh) files
        if not grids:
            raise InputError("XDMF file has no grid with triangles, quadrilaterals, tetrahedra or hexahedra", path)
        with_geo = [g for g in grids if g["points"] is not None and not g.get("facets_file")]
        if not with_geo:
            raise InputError("XDMF file has no geometry", path)
        named = [g for g in with_geo if g["name"] == MESH_GRID]
        main = named[0] if named else max(with_geo, key=lambda g: _DIM[g["type"]])
        points = main["points"]
        dim = _DIM[main["type"]]
        cell_block = main["conn"]
        point_data, cell_data, face_data = {}, {}, {}
        cell_tags = face_tags = None
        tag_name = "CellEntityIds"
        for name, center, a in main["attributes"]:
            if center == "Node" and len(a) == len(points):
                point_data[name] = a
            elif center == "Cell" and len(a) == len(cell_block):
                if cell_tags is None and a.dtype.kind in "iu" and (name in tags_candidates or name == main["name"]):
                    cell_tags, tag_name = a.reshape(-1).astype(np.int32), name
                else:
                    cell_data[name] = a
        field = dict(main["names"])
        faces = None
        for g in grids:
            if g is main:
                continue
            field.update(g["names"])
            ints = [(n, a) for n, c, a in g["attributes"] if c == "Cell" and a.dtype.kind in "iu"
                    and len(a) == len(g["conn"])]
            gdim = _DIM[g["type"]]
            if gdim == dim and ints:
                idx = _match_rows(g["conn"], cell_block)
                if (idx < 0).any():
                    raise InputError(f"grid {g['name']!r}: {int((idx < 0).sum())} tagged cells are not cells of the mesh", path)
                if cell_tags is None:
                    cell_tags = np.zeros(len(cell_block), np.int32)
                cell_tags[idx] = ints[0][1].reshape(-1)
            elif gdim == dim - 1 and faces is None:
                faces = g["conn"]
                tags = [(n, a) for n, a in ints if n in tags_candidates or n == g["name"]] or ints[:1]
                if tags:
                    face_tags = tags[0][1].reshape(-1).astype(np.int32)
                for n, c, a in g["attributes"]:
                    if c == "Cell" and len(a) == len(faces) and (not tags or n != tags[0][0]):
                        face_data[n] = a
        blocks = [meshio.CellBlock(main["type"], cell_block)]
        if faces is not None:
            blocks.append(meshio.CellBlock(_face_type(main["type"]), faces))
        cd = {}
        if cell_tags is not None or face_tags is not None:
            parts = [cell_tags if cell_tags is not None else np.zeros(len(cell_block), np.int32)]
            if faces is not None:
                parts.append(face_tags if face_tags is not None else np.zeros(len(faces), np.int32))
            cd[tag_name] = parts
        for k, v in cell_data.items():
            cd[k] = [v] + ([face_data.get(k, np.zeros((len(faces),) + v.shape[1:], v.dtype))] if faces is not None else [])
        m = meshio.Mesh(points, blocks, point_data=point_data, cell_data=cd)
        if faces is not None:
            for k, v in face_data.items():
                if k not in cd:  # a face-only array: kept on the faces (zeros on the cells)
                    m.cell_data[k] = [np.zeros((len(cell_block),) + v.shape[1:], v.dtype), v]
        prov = readers[0].provenance()
        m.field_data = dict(field)
        if prov:
            m.field_data["cardiomesh_provenance"] = prov
        return m
    finally:
        for r in readers:
            r.close()


def _face_type(ctype: str) -> str:
    return "triangle" if ctype == "tetra" else ("quad" if ctype == "hexahedron" else "line")
