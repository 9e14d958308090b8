"""Pictures of meshes with pyvista, off-screen (no display needed).

VTK's wheel renders through EGL (or OSMesa) when there is no X display; the
window class is chosen before VTK is imported so VTK never tries X first.
Tags get a fixed categorical colour map: the same tag has the same colour in
every picture (when two tags of one picture would collide, the later one takes
the next free colour, deterministically).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError
from .mesh import Surface, to_pyvista
from .kernels.topology import unique_sorted

#: categorical palette: Tableau 20, its ten strong colours first, then the ten light ones
#: turned by four places, so that tag k + 10 is not the light shade of tag k's hue (a cavity
#: wall 1 and its valve caps 10 and 11 were orange, light blue and light orange)
PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
    (197, 176, 213), (196, 156, 148), (247, 182, 210), (199, 199, 199), (219, 219, 141),
    (158, 218, 229), (174, 199, 232), (255, 187, 120), (152, 223, 138), (255, 152, 150),
]
BACKGROUND = (255, 255, 255)
VIEWS = ("iso", "front", "back", "left", "right", "top", "bottom")


def tag_colors(tags) -> dict[int, tuple[int, int, int]]:
    """Tag value -> RGB (0-255): PALETTE[tag mod 20], collisions moved to the next free colour."""
    out: dict[int, tuple[int, int, int]] = {}
    used: set[int] = set()
    for t in sorted({int(t) for t in np.asarray(tags).ravel()}):
        k = t % len(PALETTE)
        for j in range(len(PALETTE)):
            if (k + j) % len(PALETTE) not in used:
                k = (k + j) % len(PALETTE)
                break
        else:  # more than 20 tags in one picture: reuse
            k = t % len(PALETTE)
        used.add(k)
        out[t] = PALETTE[k]
    return out


def _offscreen_env() -> None:
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def parse_clip(text: str | None):
    """'X,Y,Z:NX,NY,NZ' -> (origin, unit normal)."""
    if not text:
        return None
    try:
        a, b = text.split(":")
        o = np.array([float(v) for v in a.split(",")])
        n = np.array([float(v) for v in b.split(",")])
    except ValueError:
        o = n = np.zeros(0)
    if o.shape != (3,) or n.shape != (3,) or not np.all(np.isfinite(np.r_[o, n])) or np.linalg.norm(n) == 0:
        raise InputError(f"--clip {text!r} is not X,Y,Z:NX,NY,NZ with a non-zero normal",
                         hint="e.g. --clip 0,0,0:1,0,0 keeps the side x <= 0")
    return o, n / np.linalg.norm(n)


def parse_size(text: str | None) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in str(text).lower().replace("x", ",").split(","))
    except ValueError:
        raise InputError(f"--size {text!r} is not W,H in pixels", hint="e.g. --size 800,600") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InputError(f"--size {text!r}: width and height must be 16..8192 pixels")
    return w, h


def _poly(points, faces):
    """PolyData of triangles or quads (all of one width)."""
    import pyvista as pv

    faces = np.asarray(faces, np.int64)
    cells = np.hstack([np.full((len(faces), 1), faces.shape[1], np.int64), faces]).ravel()
    return pv.PolyData(np.ascontiguousarray(points, np.float64), cells)


def _pieces(mesh, clip):
    """Surface pieces to draw: list of (pyvista PolyData, tags or None, role)."""
    if isinstance(mesh, Surface):
        poly = to_pyvista(mesh, tags_name="_tag")
        tags = mesh.tags
        if clip is not None:
            o, n = clip
            keep = (mesh.points[mesh.triangles].mean(1) - o) @ n <= 0
            poly = poly.extract_cells(np.flatnonzero(keep)).extract_surface(algorithm=None)
            tags = np.asarray(poly.cell_data["_tag"]) if mesh.tags is not None else None
        return [(poly, tags, "surface")]
    # volume: boundary faces, and with a clip the cut through the volume cells
    out = []
    faces_poly = _poly(mesh.points, mesh.faces) if mesh.n_faces else None
    if faces_poly is not None:
        if mesh.face_tags is not None:
            faces_poly.cell_data["_tag"] = mesh.face_tags
        for k, v in mesh.point_data.items():
            faces_poly.point_data[k] = v
        for k, v in mesh.face_data.items():
            faces_poly.cell_data[k] = v
    if clip is None:
        if faces_poly is None:
            from .kernels.topology import tet_boundary_faces

            if mesh.cell_type != "tetra":
                raise InputError("hexahedral mesh without boundary quads: nothing to draw")
            faces_poly = _poly(mesh.points, tet_boundary_faces(mesh.cells)[0])
            for k, v in mesh.point_data.items():
                faces_poly.point_data[k] = v
            return [(faces_poly, None, "boundary")]
        return [(faces_poly, mesh.face_tags, "boundary")]
    o, n = clip
    keep = (mesh.points[mesh.cells].mean(1) - o) @ n <= 0
    if keep.any():
        out.append(_cut_surface(mesh, keep))
    if not out:
        raise InputError("--clip removes the whole mesh", hint="the kept side is where (x - X)·N <= 0")
    return out


#: outward local faces of a positive tetrahedron and of a VTK hexahedron
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
_HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def _cut_surface(mesh, keep: np.ndarray):
    """The boundary of the kept volume cells; faces on the mesh boundary take the
    face tag, faces inside the mesh (the cut) take their cell's volume tag."""
    lf = _TET_FACES if mesh.cell_type == "tetra" else _HEX_FACES
    cells = mesh.cells[keep]
    faces = cells[:, lf].reshape(-1, lf.shape[1])
    owner = np.repeat(np.flatnonzero(keep), len(lf))
    key = np.sort(faces, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.ravel()] == 1
    faces, owner, key = faces[once], owner[once], key[once]
    tags = None
    if mesh.volume_tags is not None or mesh.face_tags is not None:
        vt = mesh.volume_tags if mesh.volume_tags is not None else np.zeros(mesh.n_cells, np.int32)
        tags = vt[owner].astype(np.int32)
        if mesh.n_faces and mesh.face_tags is not None:
            bkey = np.sort(mesh.faces, axis=1)
            allk = np.vstack([bkey, key])
            _, inv2 = np.unique(allk, axis=0, return_inverse=True)
            inv2 = inv2.ravel()
            lookup = np.full(inv2.max() + 1, -1, np.int64)
            lookup[inv2[:len(bkey)]] = np.arange(len(bkey))
            hit = lookup[inv2[len(bkey):]]
            on_b = hit >= 0
            tags[on_b] = mesh.face_tags[hit[on_b]]
    poly = _poly(mesh.points, faces)
    for k, v in mesh.point_data.items():
        poly.point_data[k] = v
    for k, v in mesh.cell_data.items():
        poly.cell_data[k] = v[owner]
    return poly, tags, "cut"


def _set_view(p, view: str):
    if view == "iso":
        p.view_isometric()
    elif view == "front":
        p.view_xz()
    elif view == "back":
        p.view_xz(negative=True)
    elif view == "right":
        p.view_yz()
    elif view == "left":
        p.view_yz(negative=True)
    elif view == "top":
        p.view_xy()
    elif view == "bottom":
        p.view_xy(negative=True)
    else:
        raise InputError(f"--view: unknown view {view!r}", hint="valid: " + ", ".join(VIEWS))


def array_names(mesh) -> list[str]:
    if isinstance(mesh, Surface):
        return sorted(set(mesh.point_data) | set(mesh.cell_data))
    return sorted(set(mesh.point_data) | set(mesh.cell_data) | set(mesh.face_data))


def render(mesh, output: str | Path | None = None, *, color: str = "tags", view: str = "iso",
           edges: bool = False, clip=None, size: tuple[int, int] = (800, 600), legend: bool = True,
           title: str | None = None, lighting: bool = True) -> np.ndarray:
    """Draw ``mesh`` and return the RGB image (h×w×3 uint8); write a PNG when ``output`` is given."""
    _offscreen_env()
    if view not in VIEWS:
        raise InputError(f"--view: unknown view {view!r}", hint="valid: " + ", ".join(VIEWS))
    pieces = _pieces(mesh, clip)
    fibre_name = None
    if color in FIBRE_COLORS:
        fibre_name = _fibre_array(mesh)
        color = "none"
    if color not in ("tags", "none"):
        names = array_names(mesh)
        if color not in names:
            raise InputError(f"no array {color!r} to colour by",
                             hint="arrays: " + (", ".join(names) or "none") + "; or --color tags")
    if color == "tags" and not any(t is not None for _, t, _ in pieces):
        color = "none"
    import pyvista as pv

    legend_items, colorbar = None, None
    width, height = size
    side = int(round(width * LEGEND_FRACTION)) if legend and (color != "none" or fibre_name) else 0
    p = pv.Plotter(off_screen=True, window_size=[width - side, height], lighting="three lights")
    p.set_background([c / 255 for c in BACKGROUND])
    common = dict(show_edges=edges, edge_color=(0.15, 0.15, 0.15), line_width=0.5,
                  lighting=lighting, smooth_shading=False, specular=0.0, ambient=0.25, diffuse=0.75)
    if color == "tags":
        all_tags = np.concatenate([t for _, t, _ in pieces if t is not None])
        cmap = tag_colors(all_tags)
        for poly, tags, _role in pieces:
            if tags is None:
                p.add_mesh(poly, color=(0.8, 0.8, 0.8), **common)
                continue
            rgb = np.array([cmap[int(t)] for t in tags], np.uint8) if len(tags) else np.zeros((0, 3), np.uint8)
            poly.cell_data["_rgb"] = rgb
            p.add_mesh(poly, scalars="_rgb", rgb=True, preference="cell", **common)
        legend_items = [(f"tag {t}", rgb) for t, rgb in cmap.items()]
    elif color == "none":
        for poly, _, _ in pieces:
            p.add_mesh(poly, color=(0.8, 0.8, 0.8), **common)
    else:
        vals = []
        for poly, _, _ in pieces:
            if color in poly.point_data:
                vals.append(np.asarray(poly.point_data[color]))
            elif color in poly.cell_data:
                vals.append(np.asarray(poly.cell_data[color]))
        flat = np.concatenate([v.reshape(len(v), -1) for v in vals]) if vals else np.zeros((0, 1))
        if flat.shape[1] > 1:
            flat = np.linalg.norm(flat, axis=1, keepdims=True)
        finite = flat[np.isfinite(flat)]
        clim = [float(finite.min()), float(finite.max())] if finite.size else [0.0, 1.0]
        if clim[0] == clim[1]:
            clim[1] = clim[0] + 1e-12
        colorbar = (color, clim)
        for poly, _, _ in pieces:
            if color not in poly.point_data and color not in poly.cell_data:
                p.add_mesh(poly, color=(0.8, 0.8, 0.8), **common)
                continue
            p.add_mesh(poly, scalars=color, cmap="viridis", clim=clim, show_scalar_bar=False, **common)
    if fibre_name is not None:
        glyphs = _fibre_glyphs(mesh, pieces, fibre_name)
        if glyphs is not None:
            import vtk

            vtk.vtkMapper.SetResolveCoincidentTopologyToPolygonOffset()   # lines over the faces they lie on
            p.add_mesh(glyphs, scalars="_rgb", rgb=True, line_width=3.0, lighting=False)
        legend_items = [("fibre along x", (228, 26, 28)), ("fibre along y", (77, 175, 74)),
                        ("fibre along z", (55, 126, 184))] if legend else None
    if title:
        p.add_text(title, position="upper_left", font_size=10, color="black")
    if clip is not None and view == "iso":  # look at the cut face
        nrm = clip[1]
        up = np.array([0.0, 0.0, 1.0]) if abs(nrm[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        across = np.cross(up, nrm)
        p.view_vector(nrm + 0.35 * across / np.linalg.norm(across) + 0.35 * up, viewup=up)
    else:
        _set_view(p, view)
    p.reset_camera()
    p.camera.zoom(1.0)
    img = p.screenshot(return_img=True)
    p.close()
    img = np.asarray(img)[..., :3].copy()
    if side:
        img = _compose(img, width, height, legend_items, colorbar if color not in ("tags", "none") else None)
    if output is not None:
        write_png(img, output)
    return img


LEGEND_FRACTION = 0.2
#: ``--color fiber``: the fibre directions as line glyphs on the drawn (clipped) mesh
FIBRE_COLORS = ("fiber", "fibers", "fibre", "fibres")
#: at most this many glyphs (every k-th position, a fixed rule: the picture is deterministic)
MAX_GLYPHS = 4000


def _fibre_array(mesh) -> str:
    for name in FIBRE_COLORS:
        if name in mesh.point_data or name in mesh.cell_data:
            return name
    raise InputError("--color fiber: the mesh has no fibre array (fiber, fibers, fibre, fibres)",
                     hint="compute them with 'cardiomesh fibers'")


def _fibre_glyphs(mesh, pieces, name: str):
    """Line segments along the fibres, centred at the drawn pieces' vertices (point
    fibres) or face centres (cell fibres: the cut faces carry their cell's value),
    coloured by direction (|f_x|, |f_y|, |f_z|) as RGB — the sign of a fibre is arbitrary."""
    import pyvista as pv

    pos, vec = [], []
    for poly, _, _ in pieces:
        if name in poly.point_data:
            faces = np.asarray(poly.faces).reshape(-1, 4)[:, 1:] if poly.n_cells else np.zeros((0, 3), np.int64)
            used = unique_sorted(faces)
            pos.append(np.asarray(poly.points)[used])
            vec.append(np.asarray(poly.point_data[name]).reshape(-1, 3)[used])
        elif name in poly.cell_data:
            pos.append(np.asarray(poly.cell_centers().points))
            vec.append(np.asarray(poly.cell_data[name]).reshape(-1, 3))
    if not pos:
        return None
    P, V = np.concatenate(pos), np.concatenate(vec)
    n = np.linalg.norm(V, axis=1)
    ok = np.isfinite(n) & (n > 0)
    P, V = P[ok], V[ok] / n[ok, None]
    if len(P) > MAX_GLYPHS:
        step = int(np.ceil(len(P) / MAX_GLYPHS))
        P, V = P[::step], V[::step]
    if len(P) == 0:
        return None
    cells = mesh.cells if hasattr(mesh, "cells") else mesh.triangles
    edge = float(np.median(np.linalg.norm(mesh.points[cells[:, 1]] - mesh.points[cells[:, 0]], axis=1)))
    half = 0.5 * max(0.9 * edge, 0.02 * mesh.diagonal())
    pts = np.vstack([P - half * V, P + half * V])
    k = len(P)
    lines = np.column_stack([np.full(k, 2), np.arange(k), np.arange(k) + k]).ravel()
    g = pv.PolyData(pts, lines=lines)
    g.cell_data["_rgb"] = (np.abs(V) * 255).astype(np.uint8)
    return g


def _compose(img3d: np.ndarray, width: int, height: int, legend_items=None, colorbar=None) -> np.ndarray:
    """The 3D picture on the left and, in a column on the right, the tag legend
    (exact tag colours) or the colour bar, drawn by matplotlib (Agg)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor=[c / 255 for c in BACKGROUND])
    canvas = FigureCanvasAgg(fig)
    w3 = img3d.shape[1] / width
    ax = fig.add_axes([0, 0, w3, 1])
    ax.imshow(img3d, interpolation="nearest", aspect="auto")
    ax.set_axis_off()
    fs = max(6, min(11, height / 40))
    if legend_items:
        handles = [Patch(facecolor=[c / 255 for c in rgb], edgecolor="none", label=label) for label, rgb in legend_items]
        fig.legend(handles=handles, loc="center left", bbox_to_anchor=(w3, 0.5), frameon=False, fontsize=fs,
                   handlelength=1.2, handleheight=1.2, borderaxespad=0.3)
    if colorbar is not None:
        import matplotlib.cm as cm
        from matplotlib.colors import Normalize

        name, clim = colorbar
        cax = fig.add_axes([w3 + 0.03, 0.12, 0.045, 0.76])
        fig.colorbar(cm.ScalarMappable(norm=Normalize(*clim), cmap="viridis"), cax=cax)
        cax.tick_params(labelsize=fs * 0.85)
        cax.set_title(name, fontsize=fs)
    canvas.draw()
    out = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return out


def write_png(img: np.ndarray, output: str | Path) -> Path:
    """Write an RGB image as PNG atomically (matplotlib's encoder: no display needed)."""
    from .io import atomic_write

    output = Path(output)

    def _w(tmp):
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.image as mpimg

        mpimg.imsave(str(tmp), img, format="png")
    atomic_write(output, _w)
    return output


def color_fraction(img: np.ndarray, rgb, tol: float = 0.06, min_brightness: float = 0.25) -> float:
    """Fraction of the picture's pixels whose colour is the shaded ``rgb``: the same
    chromaticity (lighting scales a colour) within ``tol``, excluding the background."""
    img = np.asarray(img, np.float64)[..., :3].reshape(-1, 3)
    c = np.asarray(rgb, np.float64)
    bright = img.sum(1)
    mask = (bright > min_brightness * c.sum()) & (np.abs(img - np.asarray(BACKGROUND)).sum(1) > 3)
    chrom = img / np.maximum(bright, 1e-9)[:, None]
    target = c / max(c.sum(), 1e-9)
    hit = mask & (np.abs(chrom - target).max(1) < tol)
    return float(hit.mean())


def non_background_fraction(img: np.ndarray) -> float:
    img = np.asarray(img)[..., :3].astype(np.int64)
    return float((np.abs(img - np.asarray(BACKGROUND)).sum(-1) > 6).mean())
