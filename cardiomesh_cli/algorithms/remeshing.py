"""Size-field driven, tag-preserving surface remeshing with MMG (mmgpy, MMGS).

* Cell tags are MMG triangle references: every output triangle keeps the tag of
  the region it lies in.  MMG keeps the borders between different references as
  feature curves (a point on a border moves only along it, within the Hausdorff
  distance, and borders are split to the requested size).
* Open boundary rings are *required* edges (``keep_rings``): their vertices and
  edges stay exactly as they were (coordinates restored bit-exact), so a
  remeshed surface still fits what it was connected to.
* ``tags=[...]`` remeshes only the triangles with those tags: the sub-surface is
  cut out, remeshed with its whole boundary required, and stitched back onto the
  untouched vertices.  Every other point and triangle is bit-identical (same
  coordinates, same triangles in the same order), so the result stays
  conforming with what was not remeshed.
* ``size`` is a constant edge length or one value per point (MMG's isotropic
  metric); ``gradation`` bounds the size ratio of neighbouring edges.
* Point arrays are interpolated onto new points (barycentric, on the closest
  triangle of the input); cell arrays are copied from the closest input triangle.

Pitfalls handled: MMG misreads non-contiguous arrays (everything
is passed through ``np.ascontiguousarray``); tag borders and open rings are
only kept when marked (references / required edges).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface
from ..kernels.topology import unique_sorted

#: default Hausdorff distance relative to the (median) target size
HAUSDORFF_FACTOR = 0.1


def _c(a, dtype):
    return np.ascontiguousarray(a, dtype)


def mmgs_remesh(points, triangles, refs, size, *, required_edges=None, ref_edges=None,
                hausdorff=None, gradation=1.3, hmin=None, hmax=None, angle=None, verbose=-1,
                required_gradation=None, ridge_edges=None, extra=None, local_hausdorff=None):
    """Call MMGS once.  Returns (vertices, triangles, refs, info dict).

    ``size`` a float (hsiz) or (n,) per-point sizes (isotropic metric).
    ``ridge_edges`` (k, 2): the sharp creases, given to MMG as ridges; MMG's own
    ridge detection (by ``angle``) is then switched off.  ``local_hausdorff``: {ref: distance},
    the Hausdorff distance on the triangles of those references (MMG's local parameters).
    """
    import mmgpy

    P = _c(points, np.float64)
    T = _c(triangles, np.int32)
    R = _c(refs, np.int32)
    req = np.zeros((0, 2), np.int32) if required_edges is None else _c(required_edges, np.int32).reshape(-1, 2)
    oth = np.zeros((0, 2), np.int32) if ref_edges is None else _c(ref_edges, np.int32).reshape(-1, 2)
    rdg = np.zeros((0, 2), np.int32) if ridge_edges is None else _c(ridge_edges, np.int32).reshape(-1, 2)
    edges = _c(np.vstack([req, oth, rdg]), np.int32)
    m = mmgpy.MmgMeshS()
    m.set_mesh_size(vertices=len(P), triangles=len(T), edges=len(edges))
    m.set_vertices(P)
    m.set_triangles(T, R)
    if len(edges):
        m.set_edges(edges)
        if len(req):
            m.set_required_edges(_c(np.arange(len(req)), np.int32))
        if len(rdg):
            m.set_ridge_edges(_c(len(req) + len(oth) + np.arange(len(rdg)), np.int32))
    opts: dict = {"verbose": int(verbose)}
    if ridge_edges is not None:
        opts["angle"] = 0  # MMG's IPARAM_angle: no automatic ridge detection (CLI -nr)
    sizes = np.asarray(size, np.float64)
    if sizes.ndim == 0:
        opts["hsiz"] = float(sizes)
        h_typ = float(sizes)
    else:
        m.set_field("metric", _c(sizes.reshape(-1, 1), np.float64))
        h_typ = float(np.median(sizes))
        # MMG's automatic hmin/hmax come from the bounding box; keep them clear of the
        # field (a bound close to the field distorts it: hmax = max size gave edges 30 % short)
        opts["hmin"] = float(sizes.min()) * 0.1 if hmin is None else float(hmin)
        opts["hmax"] = float(sizes.max()) * 10.0 if hmax is None else float(hmax)
    if hmin is not None and "hmin" not in opts:
        opts["hmin"] = float(hmin)
    if hmax is not None and "hmax" not in opts:
        opts["hmax"] = float(hmax)
    opts["hausd"] = float(hausdorff) if hausdorff is not None else HAUSDORFF_FACTOR * h_typ
    if gradation is not None:
        opts["hgrad"] = float(gradation)
    else:
        opts["hgrad"] = -1.0
    if required_gradation is not None:
        # gradation from required (frozen) edges; MMG's default there is 2.3
        opts["hgradreq"] = float(required_gradation)
    if angle is not None and ridge_edges is None:
        opts["ar"] = float(angle)
    if extra:
        opts.update(extra)
        opts = {k: v for k, v in opts.items() if v is not None}
    if local_hausdorff:
        lo = opts.get("hmin", 0.0)
        hi = opts.get("hmax", 1e30)
        m.set_local_parameters([{"type": "triangle", "ref": int(r), "hmin": float(lo), "hmax": float(hi),
                                 "hausd": float(d)} for r, d in sorted(local_hausdorff.items())])
    info = m.remesh(**opts)
    if int(info.get("return_code", 0)) != 0:
        raise MeshError(f"MMG remeshing failed (return code {info.get('return_code')})")
    V = np.asarray(m.get_vertices(), np.float64).reshape(-1, 3)
    F, FR = m.get_triangles_with_refs()
    F = np.asarray(F, np.int64).reshape(-1, 3)
    FR = np.asarray(FR, np.int32).reshape(-1)
    if ridge_edges is not None and len(rdg):
        # the feature edges MMG kept (borders, ridges, required edges): to follow given ridges on
        info = dict(info)
        info["edges"] = np.asarray(m.get_edges(), np.int64).reshape(-1, 2)
    return V, F, FR, info


def _drop_flaps(V, F, FR):
    """The remeshed surface without flaps: two triangles on the same three points, wound
    opposite ways (a zero-volume pocket hinged on one edge, which that edge's other two
    triangles make non-manifold; measured: biv-wall staircased on 1.2 mm voxels at size 1.5,
    where MMG left a tiny closed pocket on an edge and the quality pass collapsed it to a
    flap, and the command refused its own result).  Both triangles go, and their third point
    when nothing else uses it; nothing changes where removing them would open the surface.
    No repeated triangle (every remesh): one sort of a key per triangle
    (``validate.duplicate_cells``), the same arrays back."""
    from ..kernels import topology
    from ..validate import duplicate_cells

    dup = duplicate_cells(F)
    if not len(dup):
        return V, F, FR
    # the rows of the repeated vertex sets (rare: a few), grouped; pairs only
    S = np.sort(F, 1)
    _, inv, cnt = np.unique(S, axis=0, return_inverse=True, return_counts=True)
    rows = np.flatnonzero(cnt[inv] == 2)
    rows = rows[np.argsort(inv[rows], kind="stable")]
    a, b = rows[0::2], rows[1::2]
    # opposite windings: the same cyclic order reversed (b rotated to start at a's first point)
    rot = np.argmax(F[b] == F[a, :1], axis=1)
    fb = np.take_along_axis(F[b], (rot[:, None] + np.arange(3)[None, :]) % 3, 1)
    opposite = (fb[:, 1] == F[a, 2]) & (fb[:, 2] == F[a, 1])
    if not opposite.any():
        return V, F, FR
    keep = np.ones(len(F), bool)
    keep[a[opposite]] = keep[b[opposite]] = False
    F2, FR2 = F[keep], FR[keep]
    if int((topology.edge_info(F2).counts == 1).sum()) != int((topology.edge_info(F).counts == 1).sum()):
        return V, F, FR
    used = np.zeros(len(V), bool)
    used[F2.ravel()] = True
    if used.all():
        return V, F2, FR2
    return V[used], (np.cumsum(used) - 1)[F2], FR2


#: a surface whose mean curvature changes sign across more than this fraction of
#: its edges is a staircase (voxel/marching-cubes) surface; measured: segmentation-like
#: surfaces 0.14-0.23, smooth parametric and remeshed surfaces 0.00-0.04
STAIRCASE_SIGN_CHANGE_FRACTION = 0.08
#: :func:`staircase_cue`'s second test, for steps in long straight ridges: the share of the
#: curved edges (both ends' curvature clear of zero) across which it changes sign, and the
#: share of the edges bent by more than the angle (degrees).  Measured: an open tube along
#: the voxel axis staircased at 1.2 / 1.8 mm changes sign across 4.3 / 3.3 % of all its edges
#: (below the first test) but 10.4 / 6.6 % of its curved ones, 16 / 11 % of its edges bent by
#: more than 15°; the smooth samples and the CT surfaces: at most 4.2 % of the curved edges
#: (the RV cavity's crescent tips), and where that share is highest at most 2.8 % bent edges
STAIRCASE_CURVED_SIGN_CHANGE = 0.05
STAIRCASE_BENT_FRACTION = 0.08
STAIRCASE_BENT_ANGLE = 15.0
#: default crease angle (degrees) on segmentation-like surfaces; measured: the steps of
#: voxel staircases reach 59°, valve-plane caps meet the wall at 80° (median)
CREASE_ANGLE = 60.0
#: Hausdorff distance relative to the size of each MMG pass on segmentation-like
#: surfaces (after the pre-smoothing one pass; the former regularising pass at 1 × size
#: folded the staircased biv-wall's base band and is not needed once the steps are gone)
STAIRCASE_HAUSDORFF = (0.4,)
#: MMG's hmin / hmax relative to the size on segmentation-like surfaces (the smallest
#: and largest size of a size field): without them MMG follows the steps and the
#: jagged tag borders within the Hausdorff distance with edges down to a tenth of the size
#: (measured on the staircased biv-wall at size 1.5: 79 % -> 98 % of the edges in [h/2, 2h];
#: 0.6 rather than 0.5 once pre-smoothed: 99.6 -> 99.8 %, and lv-muscle's thickening of the
#: staircased pipeline no longer crosses itself)
STAIRCASE_HMIN_HMAX = (0.6, 1.6)
#: a last MMG pass in optimisation mode (no insertion, swaps and moves) on
#: segmentation-like surfaces (measured: worst triangle 0.30 -> 0.36 on the staircased biv-wall)
STAIRCASE_OPTIM = True
#: Taubin passes before MMG on segmentation-like surfaces, tag borders and creases
#: smoothed along themselves only, no triangle folded (kernels.feature_smoothing): the
#: zig-zag of a jagged tag border is what MMG keeps as corners it never removes (measured
#: on the staircased biv-wall at 1.5: base band 1.74x -> 1.27x the triangles asked for)
STAIRCASE_PRESMOOTH = 30
#: rebuild the sharp crease where a planar tag (a base band, a valve cap) meets a wall before
#: the pre-smoothing (kernels.feature_smoothing.sharpen_planar_creases): the segmentation's
#: smoothing rounded it, and the pre-smoothing would widen the fillet further
STAIRCASE_SHARPEN = True
#: rebuild the sharp tips of thin wedge-shaped gaps after the first pre-smoothing passes
#: (kernels.feature_smoothing.reopen_thin_tips): 1 mm voxels close the staircased biv-wall's
#: RV crescent early at its tips, and the smoothing and MMG round what is left.  Each tip comes
#: back as one clean curve (no branch, its ends on a tag border), given to MMG as a ridge in
#: place of the creases beside it (``_with_tips``), and followed through MMG into the quality
#: passes (``_tips_after``): measured on the staircased biv-wall at 1.0 / 1.5 / 3.0, RV
#: endocardium -3.2 / -3.6 / -4.9 % -> -1.6 / -1.7 / -2.1 % against the parametric surface,
#: worst triangle >= 0.375 and >= 99.76 % of the edges in [h/2, 2h] from 1.0 to 3.0.  (The crest
#: points alone, as ridges, came in 16 pieces with 14 branch points: worst triangle 0.05-0.42,
#: 98.7 % of the edges in range at 3.0.)
STAIRCASE_TIPS = True
#: when MMG's first pass still crosses at a quarter of the Hausdorff distance with rebuilt tips
#: (and the pre-smoothing does not), all runs again without the rebuild: a thin blade's rebuilt
#: tip (the staircased RV cavity on 1 mm voxels at size 2) was too thin for MMG at any distance
STAIRCASE_TIPS_FALLBACK = True
#: an MMG pass that makes a staircase surface cross itself is redone at half (then a quarter)
#: the Hausdorff distance on the tags that crossed only (MMG's local parameters), not everywhere:
#: the thin RV wedge at a rebuilt tip crossed at size 3, and a fifth of the size everywhere
#: left slivers on the base band (measured on the 1.2 mm biv-wall at 3.0: worst triangle 0.005)
STAIRCASE_LOCAL_RETRY = True
#: flips, collapses and moves around the triangles below this quality after MMG on
#: segmentation-like surfaces (kernels.sliver_cleanup; 0 = none).  Measured at 0.4 / 0.7 / 0.85
#: (`bench_segmentation.py --sweep 1.5,3`): the rows' worst triangles 0.375-0.702 / 0.375-0.713
#: / 0.375-0.831 (the 0.375 held by the base crease of the 1 mm biv-wall at 3), the published
#: capped LV cavity at 1.5 0.576 / 0.723 / 0.746 (vmtk 1.5.2: 0.66); tag areas the same at 0.7,
#: up to 0.8 points further off at 0.85, where the pass also doubled its time on the biv-walls.
#: With the ideal-point moves, the flip-and-move operation and the pass mending to 0.7 first
#: (``sliver_cleanup.STAGES``), 0.8 costs what 0.7 did (``--sweep 1,1.2,1.5,2,3``: worst
#: 0.375-0.764 -> 0.412-0.805, 15 of 25 rows higher and none lower, seg-lv-cavity 0.70 -> 0.80,
#: lv-wall on 1.5 mm voxels 0.70 -> 0.76-0.80, capped LV 0.723 -> 0.772; tag areas the same)
STAIRCASE_MIN_QUALITY = 0.8
#: MMG sharpens a cusp given as a ridge beyond what the surface has (the RV tips of the
#: staircased biv-wall at size 3: 167°, the parametric biv-wall's 155°, the staircase's 112°),
#: and a later remesh at a small Hausdorff distance folds there; the free points beside a
#: fold sharper than this (degrees between neighbouring normals) are moved to open it
STAIRCASE_MAX_DIHEDRAL = 150.0


#: on segmentation-like surfaces, interior edges longer than this many times the size (and than
#: three times the median edge: a uniformly coarse input is MMG's to refine along its curvature)
#: are bisected on the input's own triangles before MMG (``topology.split_long_edges``, after the
#: pre-smoothing; 0 = never).  A valve cap made as a fan from the centroid of its ring (hand
#: capping, ``cardiomesh cap``) has spokes of 10-25 mm: MMG rebuilds such long triangles as
#: curved patches from its normals and the cap bulges (measured at size 1.5: the published capped
#: LV cavity's cap +2.44 %, split first -1.22 %; seg-lv-cavity's ear-clipped caps +0.58 / +0.43 %
#: -> -0.34 / -0.30 %; the fans of ``cone_caps=3`` +3.7 / +2.3 % -> -0.3 / -2.1 %)
STAIRCASE_SPLIT_LONG = 2.0
#: an edge inside a tag counts as evidence of a crease only where both its triangles have at
#: least this quality: a needle's normal is set by its short edge, not by the surface (the fan
#: cap's triangles have quality 0.01-0.09 over a jagged ring, and their spokes' dihedrals of
#: 65-180° became ridges that MMG kept, meeting at the apex: worst triangle 0.07-0.12).  Tag
#: borders are judged by their median angle and keep every edge.
CREASE_MIN_QUALITY = 0.1
#: a curve of sharp edges inside a tag is a crease only where at most this fraction of its
#: points join three or more of its edges: the end of a thin blade that the voxels cut short
#: (the staircased RV cavity's crescent near its apex) is sharp all over, a network of short
#: zig-zag steps 15-24 % of whose points branch, where a crease (the RV insertion, a rebuilt
#: tip) is a chain.  Kept as ridges, its teeth stayed through the pre-smoothing and MMG (1.3 mm
#: voxels at size 4: 6 % of the edges under h/2, worst triangle 0.30); 0 keeps every curve.
CREASE_MAX_BRANCHING = 0.1


#: a tag that loses more than this share of its area in a staircase MMG pass is remeshed again
#: with half the Hausdorff distance on it alone (its chords cut inside a curved cavity); 0 = never
STAIRCASE_AREA_RETRY = 0.015
#: after the MMG passes (and its optimisation pass), the points of each planar ring a cap (a tag
#: lying in the ring's plane) borders are moved across it in its plane by the area MMG's chords
#: cut off the ring it was given (``kernels.ring_area.restore_ring_areas``): a chord of a curved ring lies inside it,
#: and on a segmentation's jagged ring the chords cut across its wiggles (measured at size 1.5:
#: seg-lv-cavity's ear-clipped caps -0.34 / -0.30 %, its cone caps down to -2.25 %)
STAIRCASE_RING_AREA = True


def _lost_area_tags(before: dict, after: dict) -> list:
    """The tags whose area in ``after`` is below ``before``'s by more than
    :data:`STAIRCASE_AREA_RETRY` ({tag: area} each, ``topology.tag_areas``)."""
    return [t for t, a in before.items() if a > 0 and after.get(t, 0.0) < (1.0 - STAIRCASE_AREA_RETRY) * a]


def _umbrella_delta(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(n, 3): the mean of each point's edge neighbours minus the point (−the point where it
    is on no edge), the umbrella Laplacian, by bincounts over the edges: no sparse matrix to
    build, no scipy to import (the staircase test of a 1M-triangle surface 0.62 → 0.46 s)."""
    n = len(points)
    i, j = edges[:, 0], edges[:, 1]
    deg = np.maximum(np.bincount(i, minlength=n) + np.bincount(j, minlength=n), 1).astype(np.float64)
    out = np.empty((n, 3))
    for ax in range(3):
        x = points[:, ax]
        out[:, ax] = (np.bincount(i, x[j], n) + np.bincount(j, x[i], n)) / deg
    out -= points
    return out


def _sign_changes(points: np.ndarray, triangles: np.ndarray) -> tuple[int, int, int]:
    """(edges across which the umbrella mean curvature changes sign, edges whose two ends
    both have a curvature clear of zero, all edges)."""
    from ..kernels import topology

    e = topology.edge_info(triangles).edges
    u = np.einsum("ij,ij->i", _umbrella_delta(points, e), topology.vertex_normals(points, triangles))
    L = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    tiny = 0.01 * float(np.median(L))
    ue = u[e]
    counted = (np.abs(ue) > tiny).all(1)
    opposite = counted & (np.sign(ue[:, 0]) != np.sign(ue[:, 1]))
    return int(opposite.sum()), int(counted.sum()), len(e)


def staircase_fraction(points: np.ndarray, triangles: np.ndarray) -> float:
    """Fraction of edges across which the (umbrella) mean curvature changes sign.

    A smooth surface changes sign along a few curves (saddles), a voxel staircase
    at almost every step: this is how ``remesh_surface`` tells segmentation output
    from smooth input (with :func:`staircase_cue`'s second test).
    """
    if len(triangles) == 0:
        return 0.0
    opposite, _, n = _sign_changes(points, triangles)
    return opposite / max(n, 1)


def staircase_cue(points: np.ndarray, triangles: np.ndarray) -> tuple[bool, str]:
    """Whether the surface is a segmentation's staircase, and what says so (or not).

    A staircase when the curvature changes sign across more than
    :data:`STAIRCASE_SIGN_CHANGE_FRACTION` of the edges; or, where the steps run in long
    straight ridges with flat strips between them (a vessel along the scanner's axis: its
    voxel columns are straight, and the curvature is zero on the strips), when it changes
    sign across more than :data:`STAIRCASE_CURVED_SIGN_CHANGE` of the edges where it is not
    zero and more than :data:`STAIRCASE_BENT_FRACTION` of the edges bend by more than
    :data:`STAIRCASE_BENT_ANGLE`.  The second test costs one more edge pass, and only where
    the first falls short with a high share on the curved edges.
    """
    if len(triangles) == 0:
        return False, "no triangles"
    opposite, counted, n = _sign_changes(points, triangles)
    frac = opposite / max(n, 1)
    said = f"curvature changes sign across {100 * frac:.0f} % of the edges"
    if frac > STAIRCASE_SIGN_CHANGE_FRACTION:
        return True, said
    curved = opposite / max(counted, 1)
    if curved > STAIRCASE_CURVED_SIGN_CHANGE:
        _, _, ang = edge_dihedrals(points, triangles)
        bent = float(np.mean(ang > STAIRCASE_BENT_ANGLE)) if len(ang) else 0.0
        if bent > STAIRCASE_BENT_FRACTION:
            return True, (f"curvature changes sign across {100 * curved:.0f} % of the edges where it is not zero, "
                          f"and {100 * bent:.0f} % of the edges bend by more than {STAIRCASE_BENT_ANGLE:g}°")
    return False, said


def edge_dihedrals(points: np.ndarray, triangles: np.ndarray):
    """Manifold interior edges (k, 2), their two triangles (k, 2) and the angle (degrees)
    between the triangles' normals (0 flat, 90 a right-angle crease)."""
    from ..kernels import topology

    n = len(points)
    he = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(he, 1)
    key = key[:, 0] * n + key[:, 1]
    skey, order = topology.sort_with_order(key)
    first = np.r_[True, skey[1:] != skey[:-1]]
    start = np.flatnonzero(first)
    count = np.diff(np.r_[start, len(skey)])
    pair = start[count == 2]
    t1, t2 = order[pair] // 3, order[pair + 1] // 3
    N = topology.triangle_normals(points, triangles)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", N[t1], N[t2]), -1.0, 1.0)))
    edges = np.sort(he[order[pair]], 1)
    return edges, np.stack([t1, t2], 1), ang


def crease_edges(points: np.ndarray, triangles: np.ndarray, tags: np.ndarray, angle: float,
                 min_length: float, max_branching: float | None = None, dropped: list | None = None) -> np.ndarray:
    """The sharp creases of a (possibly jagged) surface, as edges (k, 2).

    * A tag border (a curve between two tags) is a crease as a whole when the
      length-weighted median of its dihedral angles exceeds ``angle``: a planar cap
      on a staircase wall meets it at a jagged border whose angles scatter widely
      around the true crease angle, and a crease with gaps would make corners.
    * Inside a tag, edges sharper than ``angle`` are a crease when they form a
      connected curve at least ``min_length`` long (the steps of a voxel staircase
      are short), counting only edges whose two triangles have a quality of at least
      ``CREASE_MIN_QUALITY`` (a needle's normal says nothing about the surface), and
      when the curve is a chain, not a network: at most ``CREASE_MAX_BRANCHING`` of its
      points join three or more of its edges (the voxels' teeth along a thin blade's end).
      ``max_branching``: that fraction instead (0: every curve); ``dropped``, a list: the
      number of edges the rule left out is appended to it.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges, tri2, ang = edge_dihedrals(points, triangles)
    if len(edges) == 0:
        return np.zeros((0, 2), np.int64)
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    ta, tb = tags[tri2[:, 0]], tags[tri2[:, 1]]
    border = ta != tb
    sharp = (~border) & (ang > angle)
    if CREASE_MIN_QUALITY and sharp.any():
        from ..kernels.quality import triangle_quality

        s = np.flatnonzero(sharp)          # the sharp edges' triangles only
        q = np.minimum(triangle_quality(points, triangles[tri2[s, 0]]), triangle_quality(points, triangles[tri2[s, 1]]))
        sharp[s[q < CREASE_MIN_QUALITY]] = False
    cand = border | sharp
    idx = np.flatnonzero(cand)
    if not len(idx):
        return np.zeros((0, 2), np.int64)
    # connected curves: border edges join only border edges of the same tag pair
    pair_key = np.where(border, np.minimum(ta, tb).astype(np.int64) * 1_000_003 + np.maximum(ta, tb), -1)[idx]
    n = len(points)
    # one graph node per (vertex, curve kind); curves of different kinds never merge
    _, kind = np.unique(pair_key, return_inverse=True)
    nodes = np.concatenate([edges[idx, 0] + n * kind, edges[idx, 1] + n * kind])
    uniq, inv = np.unique(nodes, return_inverse=True)
    m = len(idx)
    g = coo_matrix((np.ones(m), (inv[:m], inv[m:])), shape=(len(uniq), len(uniq)))
    _, comp_node = connected_components(g, directed=False)
    comp = comp_node[inv[:m]]
    n_comp = int(comp.max()) + 1
    L = length[idx]
    total = np.bincount(comp, L, n_comp)
    keep = np.zeros(n_comp, bool)
    # length-weighted median dihedral per curve
    o = np.lexsort((ang[idx], comp))
    cum = np.cumsum(L[o])
    comp_start = np.r_[0, np.cumsum(np.bincount(comp, minlength=n_comp))[:-1]]
    before = np.r_[0.0, cum][comp_start]
    half = before + 0.5 * total
    pos = np.searchsorted(cum, half)  # first edge past half of its curve's length
    median = ang[idx][o][np.minimum(pos, m - 1)]
    is_border = np.zeros(n_comp, bool)
    is_border[comp[border[idx]]] = True
    keep[is_border] = median[is_border] > angle
    keep[~is_border] = total[~is_border] >= min_length
    branching = CREASE_MAX_BRANCHING if max_branching is None else float(max_branching)
    if branching:
        # per curve, the share of its points (graph nodes) where three or more of its edges meet
        branch = np.bincount(comp_node, np.bincount(inv, minlength=len(uniq)) >= 3, n_comp)
        nodes_per = np.bincount(comp_node, minlength=n_comp)
        network = keep & ~is_border & (branch > branching * nodes_per)
        keep[network] = False
        if dropped is not None:
            dropped.append(int(network[comp].sum()))
    return edges[idx[keep[comp]]]


def _with_tips(points, triangles, tags, creases: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """The creases with the rebuilt tips' curves (``tips``, edges) in place of the creases
    inside a tag that touch them or their neighbours: the sharp edges beside a rebuilt tip
    are pieces of the same crest, and MMG keeps every end and branch point of them as a corner."""
    if not len(tips):
        return creases
    from ..kernels import topology

    tips = np.sort(np.asarray(tips, np.int64), 1)
    if len(creases):
        n = len(points)
        near = np.zeros(n, bool)
        near[tips.ravel()] = True
        e = topology.edge_info(triangles).edges
        ring = near.copy()
        ring[e[near[e[:, 0]] | near[e[:, 1]]].ravel()] = True
        c = np.sort(np.asarray(creases, np.int64), 1)
        # a tag border stays: one of its triangles has another tag
        ed, tri2, _ = edge_dihedrals(points, triangles)
        key = ed[:, 0] * n + ed[:, 1]
        border_key = key[tags[tri2[:, 0]] != tags[tri2[:, 1]]]
        ck = c[:, 0] * n + c[:, 1]
        inside = ~np.isin(ck, border_key)
        creases = c[~(inside & (ring[c[:, 0]] | ring[c[:, 1]]))]
    return np.unique(np.vstack([np.asarray(creases, np.int64).reshape(-1, 2), tips]), axis=0)


def _tips_after(V0, tips, V, F, FR, mmg_edges, h) -> np.ndarray:
    """The rebuilt tips' curves on a remeshed surface: the feature edges MMG returned that
    are ridges inside a tag (not borders) with both points within a fifth of ``h`` of the tip
    curves given (``tips``, edges of the points ``V0``)."""
    if mmg_edges is None or not len(mmg_edges) or not len(tips):
        return np.zeros((0, 2), np.int64)
    from scipy.spatial import cKDTree

    e = np.sort(np.asarray(mmg_edges, np.int64), 1)
    n = len(V)
    ed, tri2, _ = edge_dihedrals(V, F)
    inner = ed[FR[tri2[:, 0]] == FR[tri2[:, 1]]]
    e = e[np.isin(e[:, 0] * n + e[:, 1], inner[:, 0] * n + inner[:, 1])]
    if not len(e):
        return e
    # distance to the tip curves' segments, sampled
    a, b = V0[tips[:, 0]], V0[tips[:, 1]]
    t = np.linspace(0.0, 1.0, 5)
    samples = (a[:, None, :] * (1 - t)[None, :, None] + b[:, None, :] * t[None, :, None]).reshape(-1, 3)
    d, _ = cKDTree(samples).query(V[unique_sorted(e)])
    close = np.zeros(n, bool)
    close[unique_sorted(e)[d <= 0.2 * h + 0.125 * float(np.linalg.norm(b - a, axis=1).max())]] = True
    return e[close[e[:, 0]] & close[e[:, 1]]]


def _boundary_edges(tris: np.ndarray) -> np.ndarray:
    from ..kernels import topology

    info = topology.edge_info(tris)
    return info.edges[info.counts == 1]


#: after MMG on a smooth surface, flips, collapses and moves around the triangles below this
#: quality (``kernels.sliver_cleanup``, the segmentation path's quality pass; 0 = none).
#: Measured at 0.5 / 0.7 / 0.8 / 0.85, worst triangle: CT blood pools of a whole-heart template
#: at size 1.5, LA 0.366 -> 0.617 / 0.703 / 0.780 / 0.819, LV 0.494 -> 0.546 / 0.699 / 0.754 /
#: 0.817 (vmtk 1.5.2: 0.835 / 0.798 with 1.47x the triangles asked); parametric lv-wall at 1.0
#: 0.656 / 0.705 / 0.800 / 0.824, biv-wall 0.464 -> 0.552 / 0.635 (a triangle at its 97° base
#: crease, at every value); below 0.8 after it: 0.45-0.72 % / 0.00-0.11 % / 0.00-0.09 % of the
#: triangles.  The cost, ~1 ms of Python per mended triangle, is what decides: a 91k-triangle
#: ellipsoid at its own edge length 1.33 / 1.57 / 2.68 s (MMG alone ~1.1 s).  With the
#: ideal-point moves and the flip-and-move operation (``kernels.sliver_cleanup``) 0.8 reaches
#: LA 0.800, LV 0.799, biv-wall 0.722, the 100k ellipsoid 0.798 (was 0.74) in the same time
SMOOTH_MIN_QUALITY = 0.8
#: the largest quality target ``remesh_surface(min_quality=)`` accepts: the pass runs ~1 ms per
#: triangle below it, and near 1 that is every triangle (an equilateral one is 1)
MAX_MIN_QUALITY = 0.95
#: MMG's default ridge angle (degrees): the smooth path's quality pass keeps these edges
MMG_RIDGE_ANGLE = 45.0


def _smooth_quality_pass(points, tris, V, F, FR, sizes, angle, min_quality, worst_first=None):
    """The quality pass on MMG's output of a smooth surface: first the edges shorter than
    :data:`SMOOTH_SHORT_COLLAPSE` × the size collapsed (``sliver_cleanup.collapse_short``: MMG
    keeps the corners where the ridges it found zig-zag, e.g. along a CT cavity's valve caps),
    then, where a triangle is below ``min_quality`` (by default :data:`SMOOTH_MIN_QUALITY`; 0:
    none) and, with ``worst_first = (q, k)``, the k worst below q
    (``sliver_cleanup.improve_worst``): tag borders, open rings and the edges sharper than
    MMG's ridge angle are kept (points on them slide along them only); kept only when it
    makes no crossing the input did not have.  Nothing to mend: the same arrays back."""
    from ..kernels import quality

    if not len(F):
        return V, F, FR
    mmg = (V, F, FR)
    h_lo = float(np.min(sizes)) if np.ndim(sizes) else float(sizes)
    ridges = None
    kept = np.arange(len(F))      # per triangle, MMG's triangle it is unchanged, else -1
    if SMOOTH_SHORT_COLLAPSE:
        from ..kernels.sliver_cleanup import collapse_short

        lim = SMOOTH_SHORT_COLLAPSE * (sizes if np.ndim(sizes) == 0 else _interpolate_sizes(points, tris, sizes, V))
        if quality.edge_lengths(V, F).min() < float(np.min(lim)):
            V, F, FR, ridges, kept = collapse_short(V, F, FR, lim, feature_edges=_mmg_ridges(V, F, angle),
                                                    max_length=2.0 * h_lo, return_kept=True)
    goal = max(min_quality, worst_first[0]) if worst_first and min_quality else min_quality
    if min_quality and quality.triangle_quality(V, F).min() < goal:
        from ..kernels.sliver_cleanup import improve_worst

        if ridges is None:
            ridges = _mmg_ridges(V, F, angle)
        V, F, FR, k2 = improve_worst(V, F, FR, min_quality=min_quality, feature_edges=ridges,
                                     max_length=2.0 * h_lo, worst_first=worst_first, return_kept=True)
        kept = np.where(k2 >= 0, kept[np.maximum(k2, 0)], -1)
    if len(F) == len(mmg[1]) and np.array_equal(F, mmg[1]) and np.array_equal(V, mmg[0]):
        return mmg
    from ..kernels.intersect import self_intersecting_pairs

    # a crossing the passes made has a triangle they changed: only those pairs are tested (a
    # whole-surface test was 1.2 s at 1M triangles; MMG's unchanged triangles are as MMG left them)
    changed = np.where(kept < 0, 3, 1).astype(np.uint8)
    if (len(self_intersecting_pairs(V, F, max_pairs=1, groups=changed))
            and not len(self_intersecting_pairs(points, tris, max_pairs=1))):
        return mmg
    return V, F, FR


def _mmg_ridges(V, F, angle) -> np.ndarray:
    """The edges sharper than MMG's ridge angle (``angle``, default :data:`MMG_RIDGE_ANGLE`)."""
    ed, _t2, ang = edge_dihedrals(V, F)
    return ed[ang > (MMG_RIDGE_ANGLE if angle is None else float(angle))]


#: (:func:`_smooth_quality_pass`) MMG's edges shorter than this fraction of the size are
#: collapsed first (0: none).  Measured at size 3: the CT LV blood pool 97.76 -> 99.93 % of
#: its edges in [h/2, 2h] (worst triangle 0.838 -> 0.847), the LA 99.56 -> 99.93 %
SMOOTH_SHORT_COLLAPSE = 0.5


def _mmg_remesh_passes(points, tris, refs, sizes, required, *, hausdorff, gradation, angle, verbose,
                       required_gradation, staircase, tol, min_quality=None, hold=None, attempt=0,
                       tips_rebuilt=True, crease_networks=False, _prepared=None):
    """MMG on a smooth surface (one pass, MMG's own ridge detection) or on a
    segmentation-like one (pre-smoothing, MMG with the creases given as ridges, a
    quality pass).

    On a staircase surface MMG's defaults go wrong: the steps become ridges, the
    jagged border of a planar cap becomes a curve to follow within a tenth of the
    size, and both are refined to a tenth of the size and graded out into the cap
    (measured: a 978 mm² cap at size 1.5 became 6,150 triangles, edges 0.11 mm).
    So on a staircase: (1) ``STAIRCASE_PRESMOOTH`` Taubin passes that keep the tag
    borders and creases as curves (smoothed along themselves only; creases inside the
    tags are found after the first 5 passes, when the steps of a raw staircase, long
    straight 90° creases themselves, have gone), so the steps and the zig-zag of the
    borders are gone; (2) MMG with the creases (``crease_edges``) as ridges, hmin/hmax
    at ``STAIRCASE_HMIN_HMAX`` × size and a Hausdorff distance of
    ``STAIRCASE_HAUSDORFF`` × size; (3) an MMG optimisation pass and local flips and
    collapses around the triangles still below ``STAIRCASE_MIN_QUALITY``
    (``kernels.sliver_cleanup``).  A pass that makes the surface cross itself where
    the input did not is redone (MMG) or dropped (the quality passes).  ``min_quality``:
    the quality passes' target instead of :data:`SMOOTH_MIN_QUALITY` /
    :data:`STAIRCASE_MIN_QUALITY` (0: no pass).  Where MMG cannot undo a crossing the
    pre-smoothing made, all of it runs again with the input's points near that crossing
    (``hold``) left where they were (``attempt``: how many times so far); where it cannot
    keep the rebuilt thin tips apart, again without them (``tips_rebuilt``); where the result
    has a triangle below :data:`CREASE_NETWORK_FLOOR` and sharp networks were left out of the
    creases, again with them kept (``crease_networks``), the better result returned.  ``_prepared``:
    what such a run shares with the first (the input's crossing test, the sharpened creases).
    """
    from .. import console
    from ..kernels import sliver_cleanup

    # the quality passes' bounded worst-first stage comes with the default targets only
    worst_first = sliver_cleanup.WORST_FIRST if min_quality is None else None
    h = float(np.median(sizes)) if np.ndim(sizes) else float(sizes)
    if not staircase:
        console.advance(stage="MMG")
        V, F, FR, _ = mmgs_remesh(points, tris, refs, sizes, required_edges=required, hausdorff=hausdorff,
                                  gradation=gradation, angle=angle, verbose=verbose,
                                  required_gradation=required_gradation)
        V, F, FR = _smooth_quality_pass(points, tris, V, F, FR, sizes, angle,
                                        SMOOTH_MIN_QUALITY if min_quality is None else min_quality, worst_first)
        return _drop_flaps(V, F, FR)
    from ..kernels.intersect import self_intersecting_pairs

    prepared = {} if _prepared is None else _prepared
    input_state: list[bool] = prepared.setdefault("input_clean", [])

    def again(**changes):
        """All of the segmentation path once more, on the same input, with ``changes``."""
        kw = dict(hausdorff=hausdorff, gradation=gradation, angle=angle, verbose=verbose,
                  required_gradation=required_gradation, staircase=staircase, tol=tol, min_quality=min_quality,
                  hold=hold, attempt=attempt, tips_rebuilt=tips_rebuilt, crease_networks=crease_networks,
                  _prepared=prepared)
        return _mmg_remesh_passes(points, tris, refs_in, sizes, required_in, **{**kw, **changes})

    refs_in, required_in = refs, required

    def folded(V2, F2) -> bool:
        """The pass made a crossing the input does not have (the input is tested once, lazily)."""
        if len(self_intersecting_pairs(V2, F2, max_pairs=1)) == 0:
            return False
        if not input_state:
            input_state.append(len(self_intersecting_pairs(points, tris, max_pairs=1)) == 0)
        return input_state[0]

    crease = CREASE_ANGLE if angle is None else float(angle)
    dropped: list[int] = []     # edges of branching sharp curves left out of the creases

    def creases(V, F, FR):
        return crease_edges(V, F, FR, crease, 3.0 * h, 0.0 if crease_networks else None, dropped)

    passes = [max(f * h, hausdorff or 0.0) for f in STAIRCASE_HAUSDORFF[:-1]]
    passes.append(hausdorff if hausdorff is not None else STAIRCASE_HAUSDORFF[-1] * h)
    req_pts = points[unique_sorted(required)] if len(required) else np.zeros((0, 3))
    h_lo = float(np.min(sizes)) if np.ndim(sizes) else float(sizes)
    h_hi = float(np.max(sizes)) if np.ndim(sizes) else float(sizes)
    hmin, hmax = STAIRCASE_HMIN_HMAX[0] * h_lo, STAIRCASE_HMIN_HMAX[1] * h_hi
    V, F, FR = points, tris, refs
    tips = np.zeros((0, 2), np.int64)
    fixed = np.zeros(len(points), bool)
    fixed[np.asarray(required, np.int64).reshape(-1)] = True
    if STAIRCASE_SHARPEN:
        from ..kernels.feature_smoothing import sharpen_planar_creases

        if "sharpened" not in prepared:
            prepared["sharpened"] = sharpen_planar_creases(V, tris, refs, fixed=fixed)
        V, refs = prepared["sharpened"]
        FR = refs
    smoothed = None
    if STAIRCASE_PRESMOOTH:
        V, tips = _presmooth(V, tris, refs, fixed if hold is None else fixed | hold, creases, tips_rebuilt)
        smoothed = V
    first_sizes = sizes
    if STAIRCASE_SPLIT_LONG:
        V, F, FR, first_sizes = _split_long(V, F, FR, sizes, tips)
    mmg_input = (V, F, FR)
    # a loose pass may fold a thin wall onto its other side (measured: the 3.5 mm RV wall of
    # a staircased biv-wall at size 3): redone with half the Hausdorff distance, twice at most
    for k, hd in enumerate(passes):
        if k and len(required):
            # the required edges survive pass 1 with their vertices: find them again
            be = _boundary_edges(F)
            idx, _ = _match_points(V, req_pts, tol)
            required = be[(idx[be] >= 0).all(1)]
        console.advance(k / len(passes), f"MMG pass {k + 1}/{len(passes)}")
        ridges = creases(V, F, FR)
        if k == 0 and len(tips):
            # the rebuilt tips' edges (the input's numbering still holds in the first pass)
            ridges = _with_tips(V, F, FR, ridges, tips)
        pass_sizes = first_sizes if k == 0 or np.ndim(sizes) == 0 else _interpolate_sizes(points, tris, sizes, V)
        crossing: set = set()
        known: list[bool] = []

        def input_nonmanifold(F=F, known=known) -> bool:
            """Whether MMG's input of this pass has non-manifold edges (found once, when asked)."""
            if not known:
                known.append(_nonmanifold(F))
            return known[0]

        pockets: list = []      # where MMG glued two sheets on an edge, per retry
        for retry in range(3):
            # again at half the Hausdorff distance (a quarter the third time) on the tags that crossed
            glob = hd if STAIRCASE_LOCAL_RETRY else hd / 2 ** retry
            local = {t: hd / 2 ** retry for t in crossing} if STAIRCASE_LOCAL_RETRY and crossing else None
            try_sizes, try_hmin = pass_sizes, hmin
            if pockets and POCKET_SIZE_FACTOR:
                try_sizes, try_hmin = _pocket_sizes(V, pass_sizes, np.vstack(pockets), h, len(pockets))
                try_hmin = min(hmin, try_hmin)
            mmg = dict(required_edges=required, ridge_edges=ridges, hausdorff=glob, gradation=gradation,
                       verbose=verbose, required_gradation=required_gradation, hmin=try_hmin, hmax=hmax)
            V2, F2, FR2, out_info = mmgs_remesh(V, F, FR, try_sizes, local_hausdorff=local, **mmg)
            pocket = _new_nonmanifold(F2, input_nonmanifold)
            if retry == 2:
                if (k == 0 and not len(pocket) and smoothed is not None and attempt < PRESMOOTH_RETRIES
                        and folded(V2, F2) and folded(smoothed, tris)):
                    # the pre-smoothing drew a thin cavity's two sheets through each other, which
                    # no Hausdorff distance undoes: all again, the input's points near it kept
                    from ..kernels.quality import median_edge_length

                    near = _near_crossings(points, smoothed, tris,
                                           3.0 * median_edge_length(points, tris) * 2 ** attempt, hold)
                    console.info(f"the pre-smoothing made the surface cross itself; again with "
                                 f"{int((near & ~fixed).sum())} points near the crossing kept")
                    return again(hold=near, attempt=attempt + 1)
                if k == 0 and not len(pocket) and len(tips) and STAIRCASE_TIPS_FALLBACK and folded(V2, F2):
                    # a rebuilt tip too thin for MMG at any Hausdorff distance: all again without
                    # the rebuild (the tip as the voxels left it)
                    console.info("MMG could not keep the rebuilt thin tips from crossing; again without them")
                    return again(tips_rebuilt=False)
                break
            if not (len(pocket) or folded(V2, F2)):
                break
            if len(pocket) and POCKET_SIZE_FACTOR:
                # MMG glued two sheets onto an edge where a thin blade is thinner than the size:
                # again with a smaller size around there (a lower Hausdorff distance on the whole
                # tag refined all of its curved parts)
                pockets.append(V2[F2[pocket]].mean(axis=1))
                console.info(f"MMG pass {k + 1}: a thin part glued onto itself (non-manifold edges) at "
                             f"size {h:.3g}; again with size {h * POCKET_SIZE_FACTOR ** len(pockets):.3g} "
                             f"within {POCKET_RADIUS * h:.3g} of it")
                continue
            if len(pocket):
                # MMG glued a tiny closed pocket onto an edge (biv-wall on 1.2 mm voxels at 1.5)
                crossing |= set(unique_sorted(FR2[pocket]).tolist())
                console.info(f"MMG pass {k + 1}: non-manifold edges at Hausdorff {hd / 2 ** retry:.3g}; "
                             f"again at {hd / 2 ** (retry + 1):.3g} on tags {', '.join(map(str, sorted(crossing)))}")
                continue
            pairs = self_intersecting_pairs(V2, F2, max_pairs=64)
            crossing |= set(unique_sorted(FR2[np.asarray(pairs, np.int64).ravel()]).tolist())
            console.info(f"MMG pass {k + 1}: the surface crosses itself at Hausdorff {hd / 2 ** retry:.3g}; "
                         f"again at {hd / 2 ** (retry + 1):.3g}"
                         + (f" on tags {', '.join(map(str, sorted(crossing)))}" if STAIRCASE_LOCAL_RETRY else ""))
        if STAIRCASE_AREA_RETRY:
            # a curved tag whose chords at this distance cut inside it (the small cavity of the
            # staircased lv-wall at size 3 lost 4.8 % of its endocardium): that tag once more at half
            # the distance, kept only if it then loses less and does not cross
            from ..kernels.topology import tag_areas

            before, after = tag_areas(V, F, FR), tag_areas(V2, F2, FR2)
            lost = _lost_area_tags(before, after)
            if lost:
                local = dict(local or {})
                local.update({t: min(local.get(t, hd / 2), hd / 2) for t in lost})
                V3, F3, FR3, info3 = mmgs_remesh(V, F, FR, pass_sizes, local_hausdorff=local, **mmg)
                again = tag_areas(V3, F3, FR3)
                if (all(abs(again.get(t, 0.0) / before[t] - 1) < abs(after.get(t, 0.0) / before[t] - 1) for t in lost)
                        and not folded(V3, F3)):
                    console.info(f"MMG pass {k + 1}: tags {', '.join(map(str, sorted(lost)))} lost area at "
                                 f"Hausdorff {hd:.3g}; again there at {hd / 2:.3g}")
                    V2, F2, FR2, out_info = V3, F3, FR3, info3
        if len(tips):
            tips = _tips_after(V, tips, V2, F2, FR2, out_info.get("edges"), h)
        V, F, FR = V2, F2, FR2
    if STAIRCASE_OPTIM:
        if len(required):
            be = _boundary_edges(F)
            idx, _ = _match_points(V, req_pts, tol)
            required = be[(idx[be] >= 0).all(1)]
        V2, F2, FR2, out_info = mmgs_remesh(V, F, FR, 1.0, required_edges=required,
                                     ridge_edges=_with_tips(V, F, FR, creases(V, F, FR), tips),
                                     hausdorff=passes[-1], gradation=None, verbose=verbose,
                                     extra={"optim": 1, "noinsert": 1, "hsiz": None})
        if not folded(V2, F2):
            if len(tips):
                tips = _tips_after(V, tips, V2, F2, FR2, out_info.get("edges"), h)
            V, F, FR = V2, F2, FR2
    if STAIRCASE_RING_AREA:
        from ..kernels.ring_area import restore_ring_areas

        keep = None
        if len(req_pts):
            keep = _match_points(V, req_pts, tol)[0] >= 0     # the required points stay
        # (a point stays where its move would take a triangle below the quality pass's target:
        # that pass neither flips nor collapses a ring's edges, so it could not mend it)
        V2, moved = restore_ring_areas(*mmg_input, V, F, FR, fixed=keep,
                                       keep_quality=STAIRCASE_MIN_QUALITY if min_quality is None else min_quality)
        if moved and not folded(V2, F):
            V = V2
    mq = STAIRCASE_MIN_QUALITY if min_quality is None else min_quality
    if mq:
        from ..kernels.sliver_cleanup import improve_worst

        features = _with_tips(V, F, FR, creases(V, F, FR), tips)
        if STAIRCASE_SHORT_COLLAPSE:
            from ..kernels.sliver_cleanup import collapse_short

            lim = STAIRCASE_SHORT_COLLAPSE * (sizes if np.ndim(sizes) == 0 else _interpolate_sizes(points, tris, sizes, V))
            V2, F2, FR2, f2 = collapse_short(V, F, FR, lim, feature_edges=features, max_length=2.0 * h_lo)
            if len(F2) != len(F) and not folded(V2, F2):
                V, F, FR, features = V2, F2, FR2, f2
        keep = None
        for _attempt in range(1 + QUALITY_PASS_RETRIES):
            V2, F2, FR2 = improve_worst(V, F, FR, min_quality=mq, feature_edges=features, max_length=2.0 * h_lo,
                                        worst_first=worst_first, fixed=keep)
            if not folded(V2, F2):
                V, F, FR = V2, F2, FR2
                break
            # the pass made the surface cross itself somewhere: again, with the points within
            # 2 h of the crossing left as MMG made them (before, the whole pass was dropped:
            # biv-wall on 1.5 mm voxels at size 1.0 kept MMG's worst triangle, 0.000)
            keep = _near_crossings(V, V2, F2, 2.0 * h, keep)
    if STAIRCASE_MAX_DIHEDRAL:
        from ..kernels.sliver_cleanup import relieve_folds

        V2 = relieve_folds(V, F, STAIRCASE_MAX_DIHEDRAL, tags=FR, min_quality=mq or 0.3)
        if not folded(V2, F):
            V = V2
    console.advance(1.0)
    V, F, FR = _drop_flaps(V, F, FR)
    if any(dropped) and CREASE_NETWORK_FLOOR and len(F):
        from ..kernels.quality import triangle_quality

        worst = float(triangle_quality(V, F).min())
        if worst < CREASE_NETWORK_FLOOR:
            # smoothed, a blade's teeth left MMG a fold the quality pass could not flatten
            # without crossing: all again with them kept as creases, and the better of the two
            console.info(f"worst triangle {worst:.2f} with the sharp networks inside the tags smoothed; "
                         "again with them kept as creases")
            V2, F2, FR2 = again(crease_networks=True)
            if len(F2) and float(triangle_quality(V2, F2).min()) > worst:
                return V2, F2, FR2
    return V, F, FR


#: before the quality pass of the segmentation path, the edges shorter than this fraction of the
#: size are collapsed where the triangles stay at or above ``sliver_cleanup.SHORT_FLOOR`` (0: none)
STAIRCASE_SHORT_COLLAPSE = 0.5


#: a segmentation path whose result has a triangle below this quality, and which left sharp
#: networks out of the creases (``CREASE_MAX_BRANCHING``), runs again with them kept and
#: returns the better result (0: never).  The staircased RV cavity on 1 mm voxels at 1.0: its
#: base's teeth smoothed, MMG left a notch in the wall beside the cap that the quality pass
#: could not flatten without crossing the cap (worst 0.18; kept as creases: 0.55)
CREASE_NETWORK_FLOOR = 0.3


#: times the segmentation path's quality pass is run again, each time with the points near
#: the crossings it made kept, before it is dropped
QUALITY_PASS_RETRIES = 2


#: times the segmentation path runs again, each time with the input's points near a crossing
#: the pre-smoothing made kept (within 3, then 6 median edges), when MMG's first pass could not
#: undo it at any Hausdorff distance
PRESMOOTH_RETRIES = 2


def _presmooth(V, tris, refs, fixed, creases, rebuild_tips: bool = True):
    """The ``STAIRCASE_PRESMOOTH`` passes that keep tag borders and creases (``creases(V, F,
    FR)``: edges) and the rebuilt thin tips (unless ``rebuild_tips`` is False) as curves;
    returns the points and the tips' edges."""
    from ..kernels.feature_smoothing import smooth_keeping_features

    tips = np.zeros((0, 2), np.int64)
    # the steps of a raw staircase are long straight creases: interior creases are
    # found after a few passes, when the steps have gone and true creases have not
    first = min(STAIRCASE_PRESMOOTH, 5)
    V = smooth_keeping_features(V, tris, refs, first, fixed=fixed)
    if STAIRCASE_TIPS and rebuild_tips:
        # (after the first passes: the normals of a raw staircase are too noisy to tell a
        # thin gap's two sheets; the rebuilt tips are kept as curves from here on)
        from ..kernels.feature_smoothing import reopen_thin_tips

        V, tips = reopen_thin_tips(V, tris, refs, fixed=fixed)
    V = smooth_keeping_features(V, tris, refs, STAIRCASE_PRESMOOTH - first, fixed=fixed,
                                feature_edges=_with_tips(V, tris, refs, creases(V, tris, refs),
                                                         tips))
    return V, tips


def _near_crossings(V, V2, F2, radius: float, keep):
    """(len(V),) bool: ``keep`` (or none) and the points of ``V`` within ``radius`` of a
    triangle of (``V2``, ``F2``) that crosses another."""
    from scipy.spatial import cKDTree

    from ..kernels.intersect import self_intersecting_pairs

    pairs = np.asarray(self_intersecting_pairs(V2, F2, max_pairs=512), np.int64).reshape(-1)
    near = np.zeros(len(V), bool) if keep is None else keep.copy()
    if len(pairs):
        c = V2[F2[unique_sorted(pairs)]].mean(1)
        d, _ = cKDTree(c).query(V, distance_upper_bound=radius)
        near |= np.isfinite(d)
    return near


def _nonmanifold(F: np.ndarray) -> bool:
    """Whether an edge of ``F`` is in more than two triangles."""
    from ..kernels import topology

    return bool((topology.edge_info(F).counts > 2).any())


def _new_nonmanifold(F_out: np.ndarray, input_nonmanifold) -> np.ndarray:
    """The triangles of ``F_out`` on an edge of more than two triangles, where the input had
    no such edge (``input_nonmanifold()``: whether it had, asked only when ``F_out`` has one,
    and once per MMG pass however often it is retried; none otherwise: a non-manifold input
    is not MMG's doing)."""
    from ..kernels import topology

    e = topology.edge_info(F_out)
    bad = e.counts > 2
    if not bad.any() or input_nonmanifold():
        return np.zeros(0, np.int64)
    return unique_sorted(np.flatnonzero(bad[e.halfedge_edge]) // 3)


#: where MMG glues two sheets of a thin blade on an edge (a non-manifold edge the input did
#: not have), the pass runs again with the size times this factor (squared the second time)
#: within :data:`POCKET_RADIUS` sizes of it, graded out (0: lower the Hausdorff distance on the
#: tag instead, which refines every curved part of it)
POCKET_SIZE_FACTOR = 0.7
POCKET_RADIUS = 3.0


def _pocket_sizes(V, sizes, centres, h, times):
    """Per point of ``V``: ``sizes`` with those within ``POCKET_RADIUS`` × h of ``centres``
    times ``POCKET_SIZE_FACTOR ** times``; and the MMG hmin that lets them be met."""
    from scipy.spatial import cKDTree

    out = np.array(np.broadcast_to(np.asarray(sizes, np.float64), (len(V),)), copy=True)
    d, _ = cKDTree(centres).query(V, distance_upper_bound=POCKET_RADIUS * h)
    f = POCKET_SIZE_FACTOR ** times
    out[np.isfinite(d)] *= f
    return out, STAIRCASE_HMIN_HMAX[0] * float(out.min())


def _split_long(V, F, FR, sizes, tips):
    """``topology.split_long_edges`` of the edges longer than ``STAIRCASE_SPLIT_LONG`` × the
    size and three times the median edge (the rebuilt tips' edges kept whole); a size
    field is extended to the new points.  Returns (V, F, FR, sizes)."""
    from ..kernels.quality import median_edge_length
    from ..kernels.topology import split_long_edges

    field = np.ndim(sizes) > 0
    limit = np.maximum(STAIRCASE_SPLIT_LONG * np.asarray(sizes, np.float64), 3.0 * median_edge_length(V, F))
    V2, F2, FR2, vals = split_long_edges(V, F, FR, limit, frozen_edges=tips,
                                         point_values=(np.asarray(sizes, np.float64),) if field else ())
    if len(F2) == len(F):
        return V, F, FR, sizes
    from .. import console

    console.info(f"edges over {STAIRCASE_SPLIT_LONG:g}x the size split on the input's triangles before MMG "
                 f"(+{len(F2) - len(F)} triangles): MMG would rebuild such long triangles (a fan cap's) as curved patches")
    return V2, F2, FR2, (vals[0] if field else sizes)


def _interpolate_sizes(points, tris, sizes, query):
    src = Surface(points, tris, None, {"h": np.asarray(sizes, np.float64)})
    return _interpolate_point_data(src, query)["h"]


def _match_points(V: np.ndarray, ref_points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """For each row of V: index into ref_points of a point within tol, else -1."""
    from scipy.spatial import cKDTree

    if len(ref_points) == 0 or len(V) == 0:
        return np.full(len(V), -1, np.int64), np.full(len(V), np.inf)
    d, i = cKDTree(ref_points).query(V, distance_upper_bound=tol)
    i = np.where(np.isfinite(d), i, -1).astype(np.int64)
    return i, d


def _interpolate_point_data(src: Surface, query: np.ndarray) -> dict:
    """Point arrays of ``src`` at ``query`` points (barycentric on the closest triangle)."""
    if not src.point_data or len(query) == 0:
        return {k: np.zeros((0,) + np.asarray(v).shape[1:], np.asarray(v).dtype) for k, v in src.point_data.items()}
    import igl

    P = _c(src.points, np.float64)
    T = _c(src.triangles, np.int64)
    Q = _c(query, np.float64)
    _, face, closest = igl.point_mesh_squared_distance(Q, P, T)
    face = np.asarray(face, np.int64).reshape(-1)
    closest = np.asarray(closest, np.float64).reshape(-1, 3)
    tri = T[face]
    bc = np.asarray(igl.barycentric_coordinates(_c(closest, np.float64), _c(P[tri[:, 0]], np.float64),
                                                _c(P[tri[:, 1]], np.float64), _c(P[tri[:, 2]], np.float64)))
    bc = np.nan_to_num(bc.reshape(-1, 3), nan=1.0 / 3.0)
    out = {}
    for k, v in src.point_data.items():
        v = np.asarray(v)
        if v.dtype.kind in "fc":
            vals = v[tri]  # (q, 3, ...)
            w = bc.reshape(bc.shape + (1,) * (vals.ndim - 2))
            out[k] = (vals * w).sum(1).astype(v.dtype)
        else:  # integer/bool arrays: the value of the nearest corner
            out[k] = v[tri[np.arange(len(tri)), np.argmax(bc, 1)]]
    return out


def _nearest_cell_data(src: Surface, centroids: np.ndarray) -> dict:
    if not src.cell_data or len(centroids) == 0:
        return {k: np.asarray(v)[:0] for k, v in src.cell_data.items()}
    import igl

    _, face, _ = igl.point_mesh_squared_distance(_c(centroids, np.float64), _c(src.points, np.float64),
                                                 _c(src.triangles, np.int64))
    face = np.asarray(face, np.int64).reshape(-1)
    return {k: np.asarray(v)[face] for k, v in src.cell_data.items()}


def _size_per_point(s: Surface, size) -> np.ndarray | float:
    arr = np.asarray(size, np.float64)
    if arr.ndim == 0:
        if not np.isfinite(arr) or arr <= 0:
            raise InputError(f"mesh size must be a positive length (got {float(arr)})")
        return float(arr)
    arr = arr.reshape(-1)
    if arr.shape[0] != s.n_points:
        raise InputError(f"size array has {arr.shape[0]} values for {s.n_points} points")
    if not np.all(np.isfinite(arr)) or (arr <= 0).any():
        raise InputError("size array must be positive and finite at every point")
    return arr


SURFACE_KINDS = ("auto", "smooth", "segmentation")


def _is_staircase(s: Surface, surface_kind: str) -> bool:
    if surface_kind != "auto":
        return surface_kind == "segmentation"
    return staircase_cue(s.points, s.triangles)[0]


def result_requirements(s: Surface) -> list[str]:
    """What a remesh of ``s`` must be before it is written (``remesh`` refuses it otherwise):
    no degenerate triangle, manifold, no crossing, and consistently oriented and closed where
    ``s`` is (an open surface stays open, an inconsistent one is not re-oriented here)."""
    from ..validate import failures_each

    state = failures_each(s, ("closed", "oriented"))
    return (["no_degenerate", "manifold", "no_self_intersections"]
            + (["oriented"] if not state["oriented"] else []) + (["closed"] if not state["closed"] else []))


def touching_components(s: Surface, gap: float) -> tuple[int, int, float]:
    """(points closer than ``gap`` to another component, components involved, the
    smallest distance between components) of a surface of several components: the
    chambers of a label mask after ``repair`` pulled their shared faces a hair apart.
    Remeshed one by one within a Hausdorff distance of the input, such neighbours cross.
    (0, 0, inf) for one component, or none that close."""
    from scipy.spatial import cKDTree

    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    if n < 2:
        return 0, 0, float("inf")
    plab = np.full(s.n_points, -1, np.int64)
    plab[s.triangles.ravel()] = np.repeat(lab, 3)
    used = np.flatnonzero(plab >= 0)
    tree = cKDTree(s.points[used])
    k = min(8, len(used))
    d, j = tree.query(s.points[used], k=k, distance_upper_bound=gap)
    other = (j < len(used)) & (plab[used][np.minimum(j, len(used) - 1)] != plab[used][:, None])
    near = np.where(other, d, np.inf).min(1)
    close = near < gap
    if not close.any():
        return 0, 0, float("inf")
    return int(close.sum()), int(len(unique_sorted(plab[used][close]))), float(near[close].min())


def remesh_surface(s: Surface, size, *, tags: list[int] | None = None, hausdorff: float | None = None,
                   gradation: float | None = 1.3, keep_rings: bool = True, angle: float | None = None,
                   verbose: int = -1, region: np.ndarray | None = None,
                   required_gradation: float | None = None, surface_kind: str = "auto",
                   min_quality: float | None = None) -> Surface:
    """Remesh ``s`` at edge length ``size`` (float, or one value per point).

    See the module docstring for what is kept.  ``tags``: remesh only those
    tags (everything else bit-identical).  ``hausdorff``: maximal distance of
    the new surface from the input (default 0.1 × size).  ``gradation``: MMG's
    hgrad (None: no gradation).  ``angle``: ridge-detection angle in degrees
    (MMG's default 45°).  ``region``: a boolean per triangle; remesh only those
    triangles (tag borders inside the region stay curves, everything outside
    bit-identical), an alternative to ``tags``.  ``required_gradation``: MMG's
    hgradreq, the size ratio allowed next to frozen (required) edges (None: MMG's
    2.3; the harmonic connection uses the gradation, see there).  ``surface_kind``:
    ``"smooth"`` (MMG's defaults: ridges detected by ``angle``, Hausdorff 0.1 ×
    size), ``"segmentation"`` (a staircase surface from a voxel mask: creases
    sharper than ``angle`` (default 60°) given as ridges after a feature-keeping
    pre-smoothing, then quality passes, see ``_mmg_remesh_passes``), or ``"auto"`` (segmentation when
    :func:`staircase_cue` says so).  ``min_quality``:
    the target of the local quality pass after MMG (triangle quality 4√3·area / Σ edge²,
    1 = equilateral; None: :data:`SMOOTH_MIN_QUALITY` on smooth surfaces,
    :data:`STAIRCASE_MIN_QUALITY` on segmentation-like ones; 0: no pass).
    """
    if min_quality is not None and not (0.0 <= float(min_quality) <= MAX_MIN_QUALITY):
        raise InputError(f"minimum quality {min_quality}: use 0 (no quality pass) to {MAX_MIN_QUALITY:g}",
                         param="min_quality")
    if surface_kind not in SURFACE_KINDS:
        raise InputError(f"surface kind {surface_kind!r} is not one of {', '.join(SURFACE_KINDS)}")
    if surface_kind == "auto" and s.n_cells:
        # decided on the whole surface, also when only some tags or a region are remeshed
        surface_kind = "segmentation" if _is_staircase(s, "auto") else "smooth"
    from ..kernels import topology

    sizes = _size_per_point(s, size)
    if s.n_cells == 0:
        raise InputError("surface has no triangles to remesh")
    stags = s.with_tags_or(0)
    diag = s.diagonal() or 1.0
    tol = 1e-9 * diag
    if region is not None:
        mask = np.asarray(region, bool).reshape(-1)
        if mask.shape[0] != s.n_cells:
            raise InputError(f"region has {mask.shape[0]} values for {s.n_cells} triangles")
        if tags is not None and len(tags):
            mask = mask & np.isin(stags, [int(t) for t in tags])
        if not mask.any():
            return s.copy()
        return _remesh_mask(s, sizes, mask, stags, hausdorff, gradation, keep_rings, angle, verbose, tol, "region",
                            required_gradation, surface_kind, min_quality=min_quality)
    if tags is not None and len(tags):
        return _remesh_tags(s, sizes, [int(t) for t in tags], stags, hausdorff, gradation, keep_rings,
                            angle, verbose, tol, required_gradation, surface_kind, min_quality)
    gap = 0.1 * float(np.min(sizes))
    close, parts, nearest = touching_components(s, gap)
    if close >= 10:
        raise MeshError(f"{parts} components of the surface touch: {close} points lie within a tenth of the size "
                        f"({gap:.3g}) of another component (nearest {nearest:.3g}), as touching chambers do; "
                        "remeshed within a Hausdorff distance of the input, they would cross",
                        hint="remesh each chamber on its own: 'cardiomesh extract IN --tags T -o chamber.vtp'")
    info = topology.edge_info(s.triangles)
    boundary = info.edges[info.counts == 1]
    req = boundary if keep_rings else np.zeros((0, 2), np.int64)
    stair = _is_staircase(s, surface_kind)
    V, F, FR = _mmg_remesh_passes(s.points, s.triangles, stags, sizes, req, hausdorff=hausdorff,
                                  gradation=gradation, angle=angle, verbose=verbose,
                                  required_gradation=required_gradation, staircase=stair, tol=tol,
                                  min_quality=min_quality)
    # required ring vertices: restore the input coordinates exactly
    if len(req):
        bv = topology.unique_sorted(req)
        idx, _ = _match_points(V, s.points[bv], tol)
        hit = idx >= 0
        V[hit] = s.points[bv[idx[hit]]]
        if hit.sum() != len(bv):
            raise MeshError(f"remeshing moved {len(bv) - int(hit.sum())} boundary-ring vertices")
    out = Surface(V, F, FR if s.tags is not None else None, {}, {}, dict(s.field_data), s.tags_source)
    if s.point_data:
        out.point_data = _interpolate_point_data(s, V)
    if s.cell_data:
        out.cell_data = _nearest_cell_data(s, V[F].mean(1))
    out.field_data.pop("_original_point_ids", None)
    return out


def _remesh_tags(s, sizes, tags, stags, hausdorff, gradation, keep_rings, angle, verbose, tol,
                 required_gradation=None, surface_kind="auto", min_quality=None) -> Surface:

    present = set(unique_sorted(stags).tolist())
    missing = [t for t in tags if t not in present]
    if missing:
        raise InputError(f"tag {', '.join(map(str, missing))} not on the surface",
                         hint="tags present: " + ", ".join(map(str, sorted(present))))
    mask = np.isin(stags, tags)
    return _remesh_mask(s, sizes, mask, stags, hausdorff, gradation, keep_rings, angle, verbose, tol,
                        f"tags {tags}", required_gradation, surface_kind, min_quality=min_quality)


def _remesh_mask(s, sizes, mask, stags, hausdorff, gradation, keep_rings, angle, verbose, tol, what,
                 required_gradation=None, surface_kind="auto", _retry: int = 0, min_quality=None) -> Surface:
    from ..kernels import topology

    sub_tris = s.triangles[mask]
    used = topology.unique_sorted(sub_tris)
    remap = np.full(s.n_points, -1, np.int64)
    remap[used] = np.arange(len(used))
    T = remap[sub_tris]
    P = s.points[used]
    sub_info = topology.edge_info(T)
    sub_boundary = sub_info.edges[sub_info.counts == 1]
    if not keep_rings:
        # open boundary edges of the whole surface may move; interfaces may not
        full = topology.edge_info(s.triangles)
        n = s.n_points
        fe = full.edges[full.counts == 1]
        fb = np.sort(used[sub_boundary], 1)
        is_open = np.isin(fb[:, 0] * n + fb[:, 1], fe[:, 0] * n + fe[:, 1])
        sub_boundary = sub_boundary[~is_open]
    sub_sizes = sizes if np.ndim(sizes) == 0 else np.asarray(sizes)[used]
    stair = _is_staircase(Surface(P, T), surface_kind)  # "auto" only when called directly
    V, F, FR = _mmg_remesh_passes(P, T, stags[mask], sub_sizes, sub_boundary, hausdorff=hausdorff,
                                  gradation=gradation, angle=angle, verbose=verbose,
                                  required_gradation=required_gradation, staircase=stair, tol=tol,
                                  min_quality=min_quality)
    # stitch: required boundary vertices map back onto the untouched ids
    bv_local = topology.unique_sorted(sub_boundary)
    idx, _ = _match_points(V, P[bv_local], tol)
    on_b = idx >= 0
    if on_b.sum() != len(bv_local):
        raise MeshError(f"remeshing {what} moved {len(bv_local) - int(on_b.sum())} vertices of their border")
    keep_tri = ~mask
    # points kept: those used by the untouched triangles or on the sub-surface border
    keep_pt = np.zeros(s.n_points, bool)
    keep_pt[s.triangles[keep_tri].ravel()] = True
    keep_pt[used[bv_local]] = True
    if not keep_tri.any() and not len(bv_local):
        keep_pt[:] = False
    old_ids = np.flatnonzero(keep_pt)
    new_index = np.full(s.n_points, -1, np.int64)
    new_index[old_ids] = np.arange(len(old_ids))
    gid = np.empty(len(V), np.int64)
    gid[on_b] = new_index[used[bv_local[idx[on_b]]]]
    fresh = np.flatnonzero(~on_b)
    gid[fresh] = len(old_ids) + np.arange(len(fresh))
    points = np.vstack([s.points[old_ids], V[fresh]])
    tris = np.vstack([new_index[s.triangles[keep_tri]], gid[F]])
    out_tags = np.concatenate([stags[keep_tri], FR]).astype(np.int32)
    out = Surface(points, tris, out_tags if s.tags is not None else None, {}, {}, dict(s.field_data), s.tags_source)
    if s.point_data:
        sub = Surface(P, T, None, {k: np.asarray(v)[used] for k, v in s.point_data.items()})
        newvals = _interpolate_point_data(sub, V[fresh])
        out.point_data = {k: np.concatenate([np.asarray(v)[old_ids], newvals[k]]) for k, v in s.point_data.items()}
    if s.cell_data:
        sub = Surface(P, T, None, {}, {k: np.asarray(v)[mask] for k, v in s.cell_data.items()})
        newc = _nearest_cell_data(sub, V[F].mean(1))
        out.cell_data = {k: np.concatenate([np.asarray(v)[keep_tri], newc[k]]) for k, v in s.cell_data.items()}
    out.field_data.pop("_original_point_ids", None)
    if _retry < 2 and keep_tri.any() and stair:
        # a staircase region may cross the untouched rest where the input did not: again with
        # half the Hausdorff distance, twice at most (smooth surfaces pay no check here)
        from ..kernels.intersect import self_intersecting_pairs

        if (len(self_intersecting_pairs(out.points, out.triangles, max_pairs=1))
                and not len(self_intersecting_pairs(s.points, s.triangles, max_pairs=1))):
            h = float(np.median(sub_sizes)) if np.ndim(sub_sizes) else float(sub_sizes)
            hd = 0.5 * (hausdorff if hausdorff is not None else (STAIRCASE_HAUSDORFF[-1] if stair else HAUSDORFF_FACTOR) * h)
            from .. import console

            console.info(f"remeshing {what}: the surface crosses itself; again at Hausdorff {hd:.3g}")
            return _remesh_mask(s, sizes, mask, stags, hd, gradation, keep_rings, angle, verbose, tol, what,
                                required_gradation, surface_kind, _retry=_retry + 1, min_quality=min_quality)
    return out


__all__ = ["remesh_surface", "mmgs_remesh", "HAUSDORFF_FACTOR", "SURFACE_KINDS", "crease_edges",
           "staircase_fraction", "staircase_cue", "edge_dihedrals"]
