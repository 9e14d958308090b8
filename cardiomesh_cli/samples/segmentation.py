"""Segmentation-like samples: what CT/MR segmentations deliver (voxel masks turned
into surfaces by marching cubes, planar valve caps with jagged borders, and the
defects real data has).

Every generator builds a voxel mask on a grid of ``voxel`` mm (voxel centres at
integer multiples of ``voxel``), extracts its surface with VTK's discrete flying
edges (vertices at the midpoints of grid edges: the staircase), and smooths it
with a few Taubin passes (uniform weights, λ = 0.5, μ = −0.53), so the staircase
partly remains, as in a mildly smoothed segmentation.  Nothing is random except
where a ``seed`` says so (numpy's PCG64 with that seed): the same name and
parameters give the same bytes.

Samples and tags:

* ``seg-lv-cavity`` — an LV blood pool (ellipsoid mask) cut by a mitral and an
  aortic valve plane, each orifice closed by a planar cap whose border is the
  jagged cut; tags 1 cavity wall, 10 mitral cap, 11 aortic cap.  Clean: closed,
  manifold, oriented outward, no self-intersections.
* ``seg-heart`` — a label mask of LV myocardium, LA, LV, RA, RV blood pools
  (the MMWHS label order, tags 1–5) made of ellipsoids painted in priority
  order, one closed flying-edges surface per label, points merged: where two
  labels touch, both surfaces share the same triangles (duplicate triangles,
  edges used by four triangles: non-manifold).
* ``seg-lv-defects`` — the cavity with the defects real data has, chosen by the
  ``defects`` bit mask: 1 coincident vertices (the aortic cap written with its own
  copies of the border vertices, so the seam is open), 2 the mitral cap wound
  opposite to the wall, 4 tiny disconnected islands (voxel noise), 8 a
  self-intersecting fold, 16 zero-area triangles.
* ``seg-lv-nonmanifold`` — the cavity with non-manifold fins (thin closed
  wedges that share one edge with the wall).  Separate from ``seg-lv-defects``
  because validation does not test self-intersections on non-manifold input, so
  a fin would hide the fold.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface
from .common import Sample
from ..kernels.topology import unique_sorted
from ..algorithms.capping import ear_clip

# tags
CAVITY_WALL, MITRAL_CAP, AORTIC_CAP = 1, 10, 11
SEG_LV_MYO, SEG_LA, SEG_LV, SEG_RA, SEG_RV = 1, 2, 3, 4, 5

# defect bits of seg-lv-defects
COINCIDENT, FLIPPED_CAP, ISLANDS, FOLD, DEGENERATE = 1, 2, 4, 8, 16
ALL_DEFECTS = COINCIDENT | FLIPPED_CAP | ISLANDS | FOLD | DEGENERATE
#: the validate check each defect bit makes fail
DEFECT_CHECKS = {COINCIDENT: ("no_coincident_vertices", "closed"), FLIPPED_CAP: ("oriented",),
                 ISLANDS: ("no_islands",), FOLD: ("no_self_intersections",), DEGENERATE: ("no_degenerate",)}

# valve planes of the cavity, in the coordinates of the unit sphere the ellipsoid
# is the image of (q = p / semi-axes): the plane u·q = c cuts off the cap u·q > c.
# Affine images of planes are planes, so the caps stay planar and apart for any
# semi-axes; the caps' angular radii (37° and 32°) leave a 17° band between them.
_MITRAL = (np.array([-0.5, 0.13, 1.0]) / np.sqrt(1.2669), 0.80)
_AORTIC = (np.array([1.0, -0.11, 0.6]) / np.sqrt(1.3721), 0.85)

#: Taubin smoothing weights (shrink, then inflate)
_TAUBIN = (0.5, -0.53)


# ------------------------------------------------------------------ voxels → surface

def _grid(lo: np.ndarray, hi: np.ndarray, voxel: float) -> list[np.ndarray]:
    """Voxel-centre coordinates along each axis covering [lo, hi] with two voxels of margin."""
    return [np.arange(np.floor(a / voxel) - 2, np.ceil(b / voxel) + 3) * voxel for a, b in zip(lo, hi)]


def _ellipsoid_mask(axes: list[np.ndarray], centre, radii) -> np.ndarray:
    q = [((x - c) / r) ** 2 for x, c, r in zip(axes, centre, radii)]
    return (q[0][:, None, None] + q[1][None, :, None] + q[2][None, None, :]) <= 1.0


def _flying_edges(labels: np.ndarray, axes: list[np.ndarray], voxel: float, value: int):
    """Points and triangles of the boundary of ``labels == value`` (VTK discrete
    flying edges: vertices at grid-edge midpoints; normals out of the label)."""
    # the two modules it needs, not ``import vtk`` (every module: ~1 s)
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkFiltersGeneral import vtkDiscreteFlyingEdges3D

    img = vtkImageData()
    img.SetDimensions(*labels.shape)
    img.SetSpacing(voxel, voxel, voxel)
    img.SetOrigin(*(float(a[0]) for a in axes))
    img.GetPointData().SetScalars(numpy_to_vtk(np.ascontiguousarray(labels.ravel(order="F"), np.uint8), deep=1))
    fe = vtkDiscreteFlyingEdges3D()
    fe.SetInputData(img)
    fe.SetValue(0, float(value))
    fe.ComputeNormalsOff()
    fe.ComputeGradientsOff()
    fe.ComputeScalarsOff()
    fe.Update()
    out = fe.GetOutput()
    if out.GetNumberOfPolys() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    pts = vtk_to_numpy(out.GetPoints().GetData()).astype(np.float64)
    tris = vtk_to_numpy(out.GetPolys().GetConnectivityArray()).astype(np.int64).reshape(-1, 3)
    return pts, tris


def _merge_grid_points(points: np.ndarray, tris: np.ndarray, origin: np.ndarray, voxel: float):
    """Merge the points that sit on the same grid-edge midpoint (exact integer keys)."""
    key = np.rint((points - origin) / (0.5 * voxel)).astype(np.int64)
    uniq, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return points[first], inv.reshape(-1)[tris]


def _outward(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Flip the triangles of every component whose signed volume is negative."""
    from ..kernels import topology

    n, lab = topology.triangle_components(len(points), tris)
    vols = topology.component_signed_volumes(points, tris, lab, n)
    flip = vols[lab] < 0
    tris = tris.copy()
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return tris


def taubin(points: np.ndarray, tris: np.ndarray, passes: int) -> np.ndarray:
    """``passes`` Taubin passes (uniform Laplacian over the unique edges, λ = 0.5,
    μ = −0.53): smooths the staircase without shrinking the shape much."""
    if passes <= 0:
        return points.copy()
    from scipy.sparse import coo_matrix, diags

    from ..kernels import topology

    e = topology.edge_info(tris).edges
    n = len(points)
    a = coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    deg = np.asarray(a.sum(1)).reshape(-1)
    w = diags(1.0 / np.maximum(deg, 1.0)) @ a   # mean of the neighbours
    p = points.copy()
    for _ in range(int(passes)):
        for f in _TAUBIN:
            p = p + f * (w @ p - p)
    return p


# ------------------------------------------------------------------ planar cut and caps

def _plane(direction: np.ndarray, level: float, semi: np.ndarray) -> tuple[np.ndarray, float]:
    """The plane u·(p/semi) = c as (unit normal n, offset d): n·p = d."""
    g = direction / semi
    norm = float(np.linalg.norm(g))
    return g / norm, level / norm


def _clip(points: np.ndarray, tris: np.ndarray, normal: np.ndarray, offset: float, snap: float):
    """Keep the part n·p <= offset.  Vertices closer than ``snap`` to the plane are
    first pushed off it to distance ``snap`` (along the normal, on their side):
    no vertex is on the plane, so each cut edge gets one new point (on the plane),
    every cut triangle is crossed by one segment, the cut curves are simple
    polygons and the pieces have no slivers thinner than ``snap``."""
    p = points.copy()
    d = p @ normal - offset
    near = np.abs(d) < snap
    side = np.where(d[near] < 0, -1.0, 1.0)
    p[near] += ((side * snap) - d[near])[:, None] * normal
    d[near] = side * snap
    below = (d < 0)[tris]                                   # per corner: kept
    n_below = below.sum(1)
    out = [tris[n_below == 3]]
    t, b = tris[(n_below == 1) | (n_below == 2)], below[(n_below == 1) | (n_below == 2)]
    # one new point per cut edge (edges whose ends are on opposite sides)
    ea, eb = t, np.roll(t, -1, axis=1)                      # edge i: corner i -> corner i+1
    cut = b != np.roll(b, -1, axis=1)
    keys = np.stack([np.minimum(ea, eb)[cut], np.maximum(ea, eb)[cut]], 1)
    ekey, inv = np.unique(keys, axis=0, return_inverse=True)
    da, db = d[ekey[:, 0]], d[ekey[:, 1]]
    newp = p[ekey[:, 0]] + (da / (da - db))[:, None] * (p[ekey[:, 1]] - p[ekey[:, 0]])
    newp -= (newp @ normal - offset)[:, None] * normal
    mid = np.full(cut.shape, -1, np.int64)
    mid[cut] = len(p) + inv.reshape(-1)
    # rotate each cut triangle so that corner 0 is the one alone on its side:
    # edges 0 (v0-v1) and 2 (v2-v0) are then the cut ones
    alone = np.where(n_below[(n_below == 1) | (n_below == 2)] == 1, np.argmax(b, 1), np.argmin(b, 1))
    r = (alone[:, None] + np.arange(3)[None, :]) % 3
    v = np.take_along_axis(t, r, 1)
    m = np.take_along_axis(mid, r, 1)
    one = b[np.arange(len(b)), alone]                       # the lone corner is kept
    out.append(np.stack([v[one, 0], m[one, 0], m[one, 2]], 1))
    out.append(np.stack([m[~one, 0], v[~one, 1], v[~one, 2]], 1))
    out.append(np.stack([m[~one, 0], v[~one, 2], m[~one, 2]], 1))
    return np.vstack([p, newp]), np.vstack(out).astype(np.int64)


def _compact(points, tris, *rest):
    used, inv = np.unique(tris, return_inverse=True)
    return (points[used], inv.reshape(-1, 3), *rest)


def _largest_component(points, tris):
    from ..kernels import topology

    n, lab = topology.triangle_components(len(points), tris)
    if n > 1:
        a = topology.triangle_areas(points, tris)
        tris = tris[lab == int(np.argmax(np.bincount(lab, weights=a)))]
    return _compact(points, tris)


def _fan(points: np.ndarray, loop: np.ndarray, normal: np.ndarray, lift: float):
    """A cap as hand capping makes one: a fan of triangles from a new point ``lift`` along
    ``normal`` (outward) from the centroid of the ring ``loop`` to each of its edges, each
    wound so that it faces ``normal``.  Returns (points with the apex, triangles)."""
    apex = len(points)
    points = np.vstack([points, points[loop].mean(0) + lift * normal])
    fan = np.stack([loop, np.roll(loop, -1), np.full(len(loop), apex)], 1)
    d1, d2 = points[fan[:, 1]] - points[fan[:, 0]], points[fan[:, 2]] - points[fan[:, 0]]
    if float(np.cross(d1, d2).sum(0) @ normal) < 0:
        fan = fan[:, ::-1]
    return points, fan


def _cut_and_cap(points, tris, planes, snap, cone: float = 0.0):
    """Cut by each (normal, offset, cap tag) plane and close each orifice by a planar cap
    (``cone`` > 0: by a fan from a point ``cone`` mm outside the ring's centroid)."""
    from ..kernels import topology

    for normal, offset, cap_tag in planes:
        points, tris = _clip(points, tris, normal, offset, snap)
        points, tris = _largest_component(points, tris)
    # caps: the boundary loops, each on one plane
    wall = tris
    caps, cap_tags = [], []
    for loop in topology.boundary_loops(wall):
        d = [float(np.abs(points[loop] @ n - o).max()) for n, o, _ in planes]
        k = int(np.argmin(d))
        if d[k] > 1e-9 * max(1.0, float(np.abs(points).max())):
            raise MeshError("sample: a boundary loop of the cut cavity is not on a valve plane")
        normal, _, cap_tag = planes[k]
        if cone > 0:
            points, c = _fan(points, loop, normal, cone)
        else:
            c = ear_clip(points, loop, normal)
        caps.append(c)
        cap_tags.append(np.full(len(c), cap_tag, np.int32))
    tris = np.vstack([wall, *caps])
    tags = np.concatenate([np.full(len(wall), CAVITY_WALL, np.int32), *cap_tags])
    return points, tris, tags


def _check_params(name, voxel, smoothing, semi):
    if not (np.isfinite(voxel) and 0.2 <= voxel <= 4.0):
        raise InputError(f"sample {name}: voxel must be between 0.2 and 4 mm (got {voxel})")
    if smoothing < 0 or smoothing > 200:
        raise InputError(f"sample {name}: smoothing must be between 0 and 200 passes (got {smoothing})")
    if not all(np.isfinite(s) and s >= 4 * voxel for s in semi):
        raise InputError(f"sample {name}: the semi-axes must be at least 4 voxels (got {list(map(float, semi))})")
    if max(semi) / voxel > 150:
        raise InputError(f"sample {name}: more than 300 voxels across (semi-axes / voxel); use a larger voxel")


def _cavity_mask(voxel, semi, islands: int = 0, seed: int = 0):
    """The cavity's voxel mask, with ``islands`` blobs of voxel noise (1-8 voxels
    each, 3-6 voxels outside the cavity, off the valve caps, apart from each other)."""
    reach = 1.0 + 7.0 * voxel / float(semi.min()) if islands else 1.0
    axes = _grid(-semi * reach, semi * reach, voxel)
    mask = _ellipsoid_mask(axes, (0, 0, 0), semi).astype(np.uint8)
    if islands:
        rng = np.random.Generator(np.random.PCG64(seed))
        lo = np.array([a[0] for a in axes])
        placed = 0
        for _ in range(1000 * islands):     # rejection sampling (a few tries per island)
            if placed == islands:
                break
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            q = u * (1.0 + (3.0 + 3.0 * rng.random()) * voxel / float(semi.min()))
            size = 1 + rng.integers(0, 2, size=3)
            if any(q @ g > c - 0.1 for g, c in (_MITRAL, _AORTIC)):
                continue
            corner = np.rint((q * semi - lo) / voxel).astype(int)
            if np.any(corner < 2) or np.any(corner + size > np.array(mask.shape) - 2):
                continue
            around = tuple(slice(c - 1, c + k + 1) for c, k in zip(corner, size))
            if mask[around].any():          # apart from the cavity and the other islands
                continue
            mask[tuple(slice(c, c + k) for c, k in zip(corner, size))] = 1
            placed += 1
        if placed < islands:
            raise InputError(f"sample: could not place {islands} islands apart from each other",
                             hint="ask for fewer islands")
    return axes, mask


#: the apex of a cone-shaped cap lies at most this many times the voxel outside its ring
MAX_CONE_CAPS = 8.0


def _cavity(name, voxel, smoothing, semi_axis_x, semi_axis_y, semi_axis_z, islands=0, seed=0, cone_caps=0.0):
    semi = np.array([semi_axis_x, semi_axis_y, semi_axis_z], float)
    _check_params(name, voxel, smoothing, semi)
    if not (np.isfinite(cone_caps) and 0.0 <= cone_caps <= MAX_CONE_CAPS * voxel):
        raise InputError(f"sample {name}: cone_caps must be between 0 and {MAX_CONE_CAPS:g} voxels "
                         f"({MAX_CONE_CAPS * voxel:g} mm; got {cone_caps})")
    axes, mask = _cavity_mask(voxel, semi, islands, seed)
    p, t = _flying_edges(mask, axes, voxel, 1)
    origin = np.array([a[0] for a in axes])
    p, t = _merge_grid_points(p, t, origin, voxel)
    p = taubin(p, t, smoothing)
    t = _outward(p, t)
    from ..kernels import topology

    n, lab = topology.triangle_components(len(p), t)
    a = topology.triangle_areas(p, t)
    main = int(np.argmax(np.bincount(lab, weights=a)))
    island_tris = t[lab != main]
    cav_p, cav_t = _compact(p, t[lab == main])
    planes = [(*_plane(g, c, semi), tag) for (g, c), tag in ((_MITRAL, MITRAL_CAP), (_AORTIC, AORTIC_CAP))]
    cp, ct, tags = _cut_and_cap(cav_p, cav_t, planes, snap=0.05 * voxel, cone=cone_caps)
    s = Surface(cp, ct, tags)
    s.field_data["sample"] = name
    islands = None
    if len(island_tris):
        ip, it = _compact(p, island_tris)
        islands = Surface(ip, it, np.full(len(it), CAVITY_WALL, np.int32))
    return s, islands


def _append(s: Surface, extra: Surface) -> Surface:
    return Surface(np.vstack([s.points, extra.points]), np.vstack([s.triangles, extra.triangles + s.n_points]),
                   np.concatenate([s.tags, extra.tags]), field_data=dict(s.field_data))


# ------------------------------------------------------------------ the samples

def seg_lv_cavity(voxel: float = 1.0, smoothing: int = 10, semi_axis_x: float = 18.0, semi_axis_y: float = 16.0,
                  semi_axis_z: float = 28.0, cone_caps: float = 0.0) -> Surface:
    """LV blood pool from a voxel mask (ellipsoid, apex −z), mitral and aortic
    orifices closed by planar caps with jagged borders (``cone_caps`` > 0: each by a
    fan from a point that far outside its ring's centroid, as capping by hand makes
    them: needles over the jagged ring).  Tags 1 wall, 10 mitral cap, 11 aortic cap."""
    s, _ = _cavity("seg-lv-cavity", voxel, smoothing, semi_axis_x, semi_axis_y, semi_axis_z, cone_caps=cone_caps)
    return s


def seg_heart(voxel: float = 1.0, smoothing: int = 5) -> Surface:
    """Four chambers and the LV myocardium from a label mask of ellipsoids."""
    if not (np.isfinite(voxel) and 0.3 <= voxel <= 4.0):
        raise InputError(f"sample seg-heart: voxel must be between 0.3 and 4 mm (got {voxel})")
    if smoothing < 0 or smoothing > 200:
        raise InputError(f"sample seg-heart: smoothing must be between 0 and 200 passes (got {smoothing})")
    # (label, centre, semi-axes) in painting order: later shapes win where they overlap
    shapes = [
        (SEG_RA, (-24.0, 6.0, 36.0), (14.0, 14.0, 13.0)),
        (SEG_LA, (3.0, 6.0, 36.0), (16.0, 14.0, 12.0)),
        (SEG_RV, (-20.0, 6.0, 0.0), (16.0, 19.0, 30.0)),
        (SEG_LV_MYO, (0.0, 0.0, -2.0), (25.0, 23.0, 36.0)),
        (SEG_LV, (0.0, 0.0, 0.0), (17.0, 15.0, 30.0)),
    ]
    base_z = 24.0     # the myocardium ends at the base plane (the atria sit on it)
    lo = np.min([np.subtract(c, r) for _, c, r in shapes], 0)
    hi = np.max([np.add(c, r) for _, c, r in shapes], 0)
    axes = _grid(lo, hi, voxel)
    labels = np.zeros([len(a) for a in axes], np.uint8)
    for lab, c, r in shapes:
        m = _ellipsoid_mask(axes, c, r)
        if lab == SEG_LV_MYO:
            m &= (axes[2] <= base_z)[None, None, :]
        labels[m] = lab
    from scipy import ndimage

    # one connected piece per label (the painting can leave specks)
    for lab, _, _ in shapes:
        comp, n = ndimage.label(labels == lab)
        if n > 1:
            sizes = np.bincount(comp.ravel())[1:]
            labels[(comp > 0) & (comp != 1 + int(np.argmax(sizes)))] = 0
    origin = np.array([a[0] for a in axes])
    pts, tris, tags = [], [], []
    offset = 0
    for lab in (SEG_LV_MYO, SEG_LA, SEG_LV, SEG_RA, SEG_RV):
        p, t = _flying_edges(labels, axes, voxel, lab)
        t = _outward(p, t)
        pts.append(p)
        tris.append(t + offset)
        tags.append(np.full(len(t), lab, np.int32))
        offset += len(p)
    p, t = _merge_grid_points(np.vstack(pts), np.vstack(tris), origin, voxel)
    p = taubin(p, t, smoothing)
    s = Surface(p, t, np.concatenate(tags))
    s.field_data["sample"] = "seg-heart"
    return s


def _add_degenerate(s: Surface, count: int = 3) -> Surface:
    """Split ``count`` wall triangles (a, b, c) into (a, m, c), (m, b, c) and the
    zero-area (a, b, m), m the midpoint of a-b: still closed, manifold, oriented."""
    p, t, g = s.points, s.triangles, s.tags
    wall = np.flatnonzero(g == CAVITY_WALL)
    pick = wall[np.linspace(0, len(wall) - 1, count + 2)[1:-1].astype(int)]
    newp, new_t = [], []
    for k, i in enumerate(pick):       # a handful of triangles
        a, b, c = t[i]
        m = len(p) + k
        newp.append(0.5 * (p[a] + p[b]))
        new_t += [[a, m, c], [m, b, c], [a, b, m]]
    keep = np.ones(len(t), bool)
    keep[pick] = False
    tris = np.vstack([t[keep], np.array(new_t)])
    tags = np.concatenate([g[keep], np.full(len(new_t), CAVITY_WALL, np.int32)])
    return Surface(np.vstack([p, newp]), tris, tags)


def _add_fold(s: Surface, voxel: float) -> Surface:
    """A self-intersecting fold: one wall vertex dragged 8 voxels sideways over the
    wall, to 0.4 voxel above it there.  The wall curves away along the way, so
    the dragged vertex's fan, folded over the triangles beside it, crosses them."""
    from ..kernels import topology

    p, t = s.points.copy(), s.triangles
    wall = unique_sorted(t[s.tags == CAVITY_WALL])
    # the wall vertex closest to the equator point on -y (away from the caps)
    target = np.array([0.0, p[:, 1].min(), 0.0])
    v = int(wall[np.argmin(np.linalg.norm(p[wall] - target, axis=1))])
    vn = topology.vertex_normals(p, t)
    tangent = np.cross(vn[v], [0.0, 0.0, 1.0])
    tangent /= np.linalg.norm(tangent)
    w = int(wall[np.argmin(np.linalg.norm(p[wall] - (p[v] + 8.0 * voxel * tangent), axis=1))])
    p[v] = p[w] + 0.4 * voxel * vn[w]
    return Surface(p, t.copy(), s.tags.copy())


def _unmerge_cap(s: Surface, tag: int) -> Surface:
    """The cap ``tag`` written with its own copies of its points (coincident
    vertices along the seam, which is open in the ids)."""
    p, t = s.points, s.triangles.copy()
    sel = s.tags == tag
    ids = unique_sorted(t[sel])
    remap = np.full(len(p), -1, np.int64)
    remap[ids] = len(p) + np.arange(len(ids))
    t[sel] = remap[t[sel]]
    return Surface(np.vstack([p, p[ids]]), t, s.tags.copy())


def seg_lv_defects(voxel: float = 1.0, smoothing: int = 10, defects: int = ALL_DEFECTS, seed: int = 0,
                   islands: int = 6) -> Surface:
    """seg-lv-cavity with the defects of the ``defects`` bit mask."""
    if not (0 <= defects <= ALL_DEFECTS):
        raise InputError(f"sample seg-lv-defects: defects must be a bit mask between 0 and {ALL_DEFECTS} (got {defects})")
    if not (1 <= islands <= 50):
        raise InputError(f"sample seg-lv-defects: islands must be between 1 and 50 (got {islands})")
    s, noise = _cavity("seg-lv-defects", voxel, smoothing, 18.0, 16.0, 28.0,
                       islands=islands if defects & ISLANDS else 0, seed=seed)
    if defects & FOLD:
        s = _add_fold(s, voxel)
    if defects & DEGENERATE:
        s = _add_degenerate(s)
    if defects & FLIPPED_CAP:
        t = s.triangles.copy()
        sel = s.tags == MITRAL_CAP
        t[sel] = t[sel][:, [0, 2, 1]]
        s = Surface(s.points, t, s.tags)
    if defects & COINCIDENT:
        s = _unmerge_cap(s, AORTIC_CAP)
    if noise is not None:
        s = _append(s, noise)
    s.field_data["sample"] = "seg-lv-defects"
    return s


def _add_fins(s: Surface, count: int, height: float) -> Surface:
    """``count`` fins: thin closed wedges (tetrahedra) that share one wall edge,
    which then has four triangles; they stand along the outward normal."""
    from ..kernels import topology

    p, t = s.points, s.triangles
    he = topology.halfedges(t)
    wall_he = np.repeat(s.tags == CAVITY_WALL, 3)
    # wall edges on the +y side (away from the caps), ordered by the height z of
    # their midpoints: the fins stand at evenly spread heights
    cand = np.flatnonzero(wall_he & (he[:, 0] < he[:, 1]))
    mids = 0.5 * (p[he[cand, 0]] + p[he[cand, 1]])
    cand = cand[mids[:, 1] > 0.8 * p[:, 1].max()]
    cand = cand[np.argsort(0.5 * (p[he[cand, 0], 2] + p[he[cand, 1], 2]), kind="stable")]
    pick = cand[np.linspace(0, len(cand) - 1, count + 2)[1:-1].astype(int)]
    vn = topology.vertex_normals(p, t)
    newp, new_t = [], []
    for a, b in he[pick]:     # a few fins
        mid = 0.5 * (p[a] + p[b])
        n = vn[a] + vn[b]
        n /= np.linalg.norm(n)
        e = p[b] - p[a]
        side = np.cross(n, e)
        side /= np.linalg.norm(side)
        c, d = len(p) + len(newp), len(p) + len(newp) + 1
        newp += [mid + height * n + 0.1 * height * side, mid + height * n - 0.1 * height * side]
        new_t += [[a, b, c], [b, a, d], [a, c, d], [b, d, c]]
    pts = np.vstack([p, newp])
    tris = np.vstack([t, np.array(new_t)])
    tris[len(t):] = _outward_block(pts, tris[len(t):])
    return Surface(pts, tris, np.concatenate([s.tags, np.full(len(new_t), CAVITY_WALL, np.int32)]))


def _outward_block(points, tets_faces):
    """Orient each fin's four triangles outward (positive signed volume per fin)."""
    from ..kernels import topology

    out = tets_faces.copy()
    for k in range(0, len(out), 4):      # a few fins
        f = out[k:k + 4]
        if topology.signed_volume(points, f) < 0:
            out[k:k + 4] = f[:, [0, 2, 1]]
    return out


def seg_lv_nonmanifold(voxel: float = 1.0, smoothing: int = 10, fins: int = 3, fin_height: float = 2.0) -> Surface:
    """seg-lv-cavity with non-manifold fins on the wall."""
    if not (1 <= fins <= 20):
        raise InputError(f"sample seg-lv-nonmanifold: fins must be between 1 and 20 (got {fins})")
    if not (np.isfinite(fin_height) and 0.2 <= fin_height <= 10):
        raise InputError(f"sample seg-lv-nonmanifold: fin_height must be between 0.2 and 10 mm (got {fin_height})")
    s, _ = _cavity("seg-lv-nonmanifold", voxel, smoothing, 18.0, 16.0, 28.0)
    s = _add_fins(s, fins, fin_height)
    s.field_data["sample"] = "seg-lv-nonmanifold"
    return s


# ------------------------------------------------------------------ any sample, as a segmentation gives it

#: tag of the fans that close an open surface's rings while it is voxelised (removed after)
_FAN = -1


def _close_rings(points: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``points, tris`` with every boundary ring closed by a fan to its centroid (the
    fans' triangles appended after the surface's)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..kernels import topology

    bd = topology.boundary_halfedges(tris)
    if len(bd) == 0:
        return points, tris
    n = len(points)
    g = coo_matrix((np.ones(len(bd)), (bd[:, 0], bd[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    ring, ring_ids = np.unique(lab[bd[:, 0]], return_inverse=True)
    centres = np.zeros((len(ring), 3))
    np.add.at(centres, ring_ids, points[bd[:, 0]])
    centres /= np.bincount(ring_ids, minlength=len(ring))[:, None]
    fans = np.column_stack([bd[:, 1], bd[:, 0], n + ring_ids])   # against the rings' direction
    return np.vstack([points, centres]), np.vstack([tris, fans])


def staircase(surface: Surface, voxel: float = 1.0, smoothing: int = 5) -> Surface:
    """``surface`` as a segmentation would deliver it: its inside painted into a voxel
    mask of ``voxel`` mm (generalised winding number > 1/2; open rings are first closed
    by fans), the mask's boundary extracted by discrete flying edges (the staircase),
    ``smoothing`` Taubin passes, and every new triangle tagged with the tag of the
    nearest triangle of ``surface`` (tag borders become jagged, as label borders are).
    An open surface stays open: the triangles nearest to the fans are removed, so each
    ring comes back as a jagged border.  Components are oriented out of the mask (a
    shell's inner sphere faces its centre)."""
    import igl

    from ..kernels import topology

    if not (0.2 <= voxel <= 4.0):
        raise InputError(f"staircase voxel {voxel:g} mm: use 0.2 to 4 mm")
    if smoothing < 0 or smoothing > 100:
        raise InputError(f"staircase smoothing {smoothing}: use 0 to 100 passes")
    pts = np.asarray(surface.points, np.float64)
    tris = np.asarray(surface.triangles, np.int64)
    cp, ct = _close_rings(pts, tris)
    lo, hi = cp.min(0), cp.max(0)
    if float((hi - lo).max()) / voxel > 256:
        raise InputError(f"staircase: more than 256 voxels across at voxel {voxel:g} mm; use a larger voxel")
    axes = _grid(lo, hi, voxel)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside = np.abs(igl.fast_winding_number(cp, ct, grid)) > 0.5
    mask = inside.reshape(tuple(len(a) for a in axes)).astype(np.uint8)
    # voxels the thin places leave alone (a handful each) are dropped, as a segmentation's
    # clean-up would: seg-lv-defects has islands on purpose, a staircased sample none
    from scipy import ndimage

    comp, n_comp = ndimage.label(mask)
    if n_comp > 1:
        sizes = np.bincount(comp.reshape(-1))
        sizes[0] = 0
        mask = (sizes >= 0.01 * sizes.max())[comp].astype(np.uint8)
    p, t = _flying_edges(mask, axes, voxel, 1)
    if len(t) == 0:
        raise MeshError(f"staircase: nothing is inside the surface at voxel {voxel:g} mm; use a smaller voxel")
    p, t = _merge_grid_points(p, t, np.array([a[0] for a in axes]), voxel)
    p = taubin(p, t, smoothing)
    # orientation: per component, the normals of a few triangles must point out of the mask
    n, lab = topology.triangle_components(len(p), t)
    normals = topology.triangle_normals(p, t)
    probe = p[t].mean(axis=1) + 0.3 * voxel * normals
    order = np.argsort(lab, kind="stable")
    starts = np.searchsorted(lab[order], np.arange(n))
    counts = np.bincount(lab, minlength=n)
    k = 31  # probes per component, evenly spread over its triangles: a majority vote (5 were
    # fooled on a thin tube whose ends lie on voxel planes)
    pick = order[(starts[:, None] + (np.arange(k)[None, :] * counts[:, None]) // k).reshape(-1)]
    outside = np.abs(igl.fast_winding_number(cp, ct, probe[pick])) < 0.5
    flip = outside.reshape(n, k).sum(1) < (k + 1) // 2
    t = t.copy()
    t[flip[lab]] = t[flip[lab]][:, [0, 2, 1]]
    normals[flip[lab]] *= -1.0
    # tags from the nearest original triangle; the fans' triangles go
    _, nearest, _ = igl.point_mesh_squared_distance(p[t].mean(axis=1), cp, ct)
    tags = np.full(len(t), _FAN, np.int64)
    own = nearest < len(tris)
    tags[own] = np.asarray(surface.tags, np.int64)[nearest[own]]
    keep = tags != _FAN
    if len(ct) > len(tris):
        # an open surface: the smoothing rounded the crease where the fans were; the rim that
        # turns towards a fan goes too (its normals leave the original's), and the crumbs it leaves
        turned = np.einsum("ij,ij->i", normals, topology.triangle_normals(cp, ct)[nearest]) < 0.5
        keep &= ~turned
        if not keep.any():
            raise MeshError(f"staircase: at voxel {voxel:g} mm nothing of this open surface is left once its rims "
                            "are trimmed (the surface is too thin or small for the voxel); use a smaller voxel")
        n_kept, lab_kept = topology.triangle_components(len(p), t[keep])
        sizes = np.bincount(lab_kept, minlength=n_kept)
        idx = np.flatnonzero(keep)
        keep[idx[sizes[lab_kept] < 0.02 * sizes.max()]] = False
    p2, t2 = _compact(p, t[keep])
    return Surface(p2, t2, tags[keep].astype(np.int32), field_data=dict(surface.field_data))


# ------------------------------------------------------------------ registry entries

_DEFAULT_DEFECT_CHECKS = tuple(dict.fromkeys(c for bit, cs in DEFECT_CHECKS.items() if ALL_DEFECTS & bit for c in cs))

#: the registry entries of this group (see :mod:`cardiomesh_cli.samples`)
SEGMENTATION_SAMPLES: list[Sample] = [
    Sample("seg-lv-cavity", seg_lv_cavity,
           "segmentation-like LV cavity: voxel-mask ellipsoid (apex -z) by flying edges, staircase partly smoothed, "
           "mitral and aortic orifices closed by planar caps with jagged borders (sharp crease)", True,
           {CAVITY_WALL: "cavity wall", MITRAL_CAP: "mitral cap", AORTIC_CAP: "aortic cap"}, group="segmentation"),
    Sample("seg-heart", seg_heart,
           "segmentation-like heart: label mask of ellipsoids, one flying-edges surface per label; touching chambers "
           "share triangles (duplicates, non-manifold edges)", True,
           {SEG_LV_MYO: "LV myocardium", SEG_LA: "LA", SEG_LV: "LV", SEG_RA: "RA", SEG_RV: "RV"},
           defects=("no_duplicate_cells", "manifold"), group="segmentation"),
    Sample("seg-lv-defects", seg_lv_defects,
           "seg-lv-cavity with the defects of the 'defects' bit mask: 1 coincident vertices (aortic cap unmerged), "
           "2 mitral cap wound opposite, 4 tiny islands (voxel noise), 8 self-intersecting fold, 16 zero-area triangles",
           False, {CAVITY_WALL: "cavity wall", MITRAL_CAP: "mitral cap", AORTIC_CAP: "aortic cap"},
           defects=_DEFAULT_DEFECT_CHECKS, group="segmentation"),
    Sample("seg-lv-nonmanifold", seg_lv_nonmanifold,
           "seg-lv-cavity with non-manifold fins (thin closed wedges sharing one wall edge each)", True,
           {CAVITY_WALL: "cavity wall", MITRAL_CAP: "mitral cap", AORTIC_CAP: "aortic cap"},
           defects=("manifold",), group="segmentation"),
]

#: help text of the parameters the generators of this group add
SEGMENTATION_PARAMETER_HELP: dict[str, str] = {
    "voxel": "segmentation voxel edge length (mm, 0.2-4): the staircase step of the seg-* samples",
    "smoothing": "Taubin smoothing passes on the seg-* surfaces (count; 0 = the raw voxel staircase)",
    "semi_axis_x": "seg-lv-cavity ellipsoid semi-axis along x (mm)",
    "semi_axis_y": "seg-lv-cavity ellipsoid semi-axis along y (mm)",
    "semi_axis_z": "seg-lv-cavity ellipsoid semi-axis along z, the long axis (mm)",
    "cone_caps": "seg-lv-cavity: 0 = planar caps; > 0 = each orifice closed by a fan from a point this far "
                 "outside its ring's centroid, as capping by hand makes them (mm, at most 8 voxels)",
    "defects": "seg-lv-defects bit mask (integer, sum of): 1 coincident vertices, 2 flipped mitral cap, "
               "4 islands, 8 self-intersecting fold, 16 zero-area triangles; 31 = all",
    "seed": "seg-lv-defects random seed for the island positions (integer)",
    "islands": "seg-lv-defects number of voxel-noise islands (count, 1-50)",
    "fins": "seg-lv-nonmanifold number of non-manifold fins (count, 1-20)",
    "fin_height": "seg-lv-nonmanifold fin height along the normal (mm)",
}
