"""Parametric idealised cardiac geometries (``cardiomesh sample``).

Every generator returns a tagged :class:`~cardiomesh_cli.mesh.Surface` in mm that
is manifold, consistently oriented, free of self-intersections, closed where
stated, with minimum triangle quality >= :data:`MIN_QUALITY` — checked before it
is returned (a failure raises :class:`~cardiomesh_cli.errors.MeshError`).  The
output is deterministic: the same parameters give the same bytes.

The curved geometries are built with gmsh's OpenCASCADE kernel (ellipsoids are
scaled spheres, the base is cut by a half-space box, the biventricular wall is
``(LV epi ∪ RV epi) − LV endo − (RV endo − LV epi)``), meshed with
``mesh.generate(2)``; every CAD face is then tagged by the primitive it lies on
(so rings between tags are conforming: the faces share the curve's nodes).  The
tube and the shell's spheres (cubed spheres: no poles) are structured parametric
meshes.  gmsh is imported inside the functions.

Conventions (those of the sample data the paper's pipelines were first run on): LV long axis x with the apex at +x and a
flat base plane x = ``base``; biventricular long axis z with the apex at −z and
the base plane z = ``base_z``.  Closed surfaces have outward normals (out of the
wall material, resp. out of the blood pool for cavities); open chamber surfaces
have normals pointing out of the blood pool.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Surface
from .common import (BIV_BASE, BIV_EPI, BIV_LV_CAP, BIV_LV_ENDO, BIV_MYOCARDIUM, BIV_RV_CAP, BIV_RV_ENDO, ENDO_CAP,
                     EPI_CAP, HEART_AORTA, HEART_LA, HEART_LV, HEART_LV_MYO, HEART_PA, HEART_RA, HEART_RV, LV_BASE,
                     LV_ENDO, LV_EPI, LV_MYOCARDIUM,
                     SHELL_INNER, SHELL_OUTER, _check, _closest, _ell_level, _extract, _generate, _gmsh_model,
                     _orient, _positive, _ellipsoid, _halfspace_box)


# --------------------------------------------------------------------- LV

def _lv_checks(name, size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base):
    _positive(name, size=size, r_endo_short=r_endo_short, r_endo_long=r_endo_long,
              r_epi_short=r_epi_short, r_epi_long=r_epi_long)
    if not (r_endo_short < r_epi_short and r_endo_long < r_epi_long):
        raise InputError(f"sample {name}: the endocardium must lie inside the epicardium "
                         "(r_endo_short < r_epi_short and r_endo_long < r_epi_long)")
    if not (-r_endo_long < base < r_endo_long):
        raise InputError(f"sample {name}: base {base} must cut the endocardium (|base| < r_endo_long = {r_endo_long})")


def lv_wall(size: float = 2.5, r_endo_short: float = 8.0, r_endo_long: float = 20.0,
            r_epi_short: float = 12.0, r_epi_long: float = 24.0, base: float = -6.0) -> Surface:
    """LV myocardium: truncated ellipsoidal shell, closed; tags 5 BASE, 6 ENDO, 7 EPI."""
    _lv_checks("lv-wall", size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base)
    endo_r = (r_endo_long, r_endo_short, r_endo_short)
    epi_r = (r_epi_long, r_epi_short, r_epi_short)
    with _gmsh_model("lv-wall", size) as gmsh:
        occ = gmsh.model.occ
        epi = _ellipsoid(occ, (0, 0, 0), epi_r)
        endo = _ellipsoid(occ, (0, 0, 0), endo_r)
        wall, _ = occ.cut([(3, epi)], [(3, endo)])
        box = _halfspace_box(occ, 0, base, True, 4 * r_epi_long)
        occ.cut(wall, [(3, box)])
        occ.synchronize()
        _generate(gmsh)

        def classify(p):
            return _closest(p, {LV_BASE: p[:, 0] - base, LV_ENDO: _ell_level(p, (0, 0, 0), endo_r),
                                LV_EPI: _ell_level(p, (0, 0, 0), epi_r)})
        s = _extract(gmsh, classify)
    return _check(_orient(s), "lv-wall", closed=True)


def _cut_ellipsoid(gmsh, radii, cut_x) -> None:
    """An origin-centred ellipsoid with the half-space x < cut_x removed (OCC)."""
    occ = gmsh.model.occ
    e = _ellipsoid(occ, (0, 0, 0), radii)
    box = _halfspace_box(occ, 0, cut_x, True, 4 * max(radii))
    occ.cut([(3, e)], [(3, box)])
    occ.synchronize()


def _capped_ellipsoid(name, size, radii, cut_x, body_tag, cap_tag) -> Surface:
    with _gmsh_model(name, size) as gmsh:
        _cut_ellipsoid(gmsh, radii, cut_x)
        _generate(gmsh)

        def classify(p):
            if cap_tag is None and np.abs(p[:, 0] - cut_x).max() < 1e-6 * max(radii):
                return None
            return _closest(p, {cap_tag if cap_tag is not None else -1: p[:, 0] - cut_x,
                                body_tag: _ell_level(p, (0, 0, 0), radii)})
        return _extract(gmsh, classify)


def lv_endo(size: float = 2.5, r_endo_short: float = 8.0, r_endo_long: float = 20.0,
            r_epi_short: float = 12.0, r_epi_long: float = 24.0, base: float = -6.0,
            endo_extension: float = 3.0) -> Surface:
    """Closed LV endocardium as a segmentation gives it: the endo ellipsoid cut at
    x = base − endo_extension (so it pokes out through the epicardium's base cap);
    tags 6 ENDO, 101 cap."""
    _lv_checks("lv-endo", size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base)
    _positive("lv-endo", endo_extension=endo_extension)
    cut = base - endo_extension
    if cut <= -r_endo_long + 0.5 * size:
        raise InputError(f"sample lv-endo: base - endo_extension = {cut} must lie above the endocardium's "
                         f"far end x = {-r_endo_long} (by at least half the size)")
    s = _capped_ellipsoid("lv-endo", size, (r_endo_long, r_endo_short, r_endo_short), cut, LV_ENDO, ENDO_CAP)
    return _check(_orient(s), "lv-endo", closed=True)


def lv_epi(size: float = 2.5, r_endo_short: float = 8.0, r_endo_long: float = 20.0,
           r_epi_short: float = 12.0, r_epi_long: float = 24.0, base: float = -6.0,
           endo_extension: float = 3.0) -> Surface:
    """Closed LV epicardium: the epi ellipsoid closed by a flat cap at x = base;
    tags 7 EPI, 102 cap.  Same parameters as lv-endo (the endo ones are unused)."""
    _lv_checks("lv-epi", size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base)
    s = _capped_ellipsoid("lv-epi", size, (r_epi_long, r_epi_short, r_epi_short), base, LV_EPI, EPI_CAP)
    return _check(_orient(s), "lv-epi", closed=True)


def _set_ring_points(gmsh, plane_x: float, n: int, tol: float) -> None:
    """Make the boundary ring in the plane x = plane_x have n nodes."""
    curves = []
    for _, c in gmsh.model.getEntities(1):
        b = gmsh.model.getBoundingBox(1, c)
        if abs(b[0] - plane_x) < tol and abs(b[3] - plane_x) < tol and gmsh.model.occ.getMass(1, c) > tol:
            curves.append(c)
    if not curves:
        return
    lens = np.array([gmsh.model.occ.getMass(1, c) for c in curves])
    counts = np.maximum(1, np.round(n * lens / lens.sum()).astype(int))
    counts[np.argmax(counts)] += n - counts.sum()
    for c, k in zip(curves, counts):
        gmsh.model.mesh.setTransfiniteCurve(c, int(k) + 1)


def _open_ellipsoid(name, size, radii, cut_x, tag, ring_points) -> Surface:
    with _gmsh_model(name, size) as gmsh:
        _cut_ellipsoid(gmsh, radii, cut_x)
        if ring_points:
            _set_ring_points(gmsh, cut_x, int(ring_points), 1e-3 * max(radii))
        _generate(gmsh)

        def classify(p):
            return None if np.abs(p[:, 0] - cut_x).max() < 1e-6 * max(radii) else tag
        return _extract(gmsh, classify)


def lv_open(size: float = 2.0, r_short: float = 8.0, r_long: float = 20.0, base: float = -6.0,
            ring_points: int = 0) -> Surface:
    """Open LV endocardium: the ellipsoid (long axis x, apex +x) cut at x = base,
    one boundary ring at x = base; tag 1.  ring_points = 0: from the size."""
    _positive("lv-open", size=size, r_short=r_short, r_long=r_long)
    if not (-r_long < base < r_long):
        raise InputError(f"sample lv-open: base {base} must cut the ellipsoid (|base| < r_long = {r_long})")
    if ring_points and ring_points < 8:
        raise InputError("sample lv-open: ring_points must be 0 (automatic) or at least 8")
    s = _open_ellipsoid("lv-open", size, (r_long, r_short, r_short), base, 1, ring_points)
    return _check(_orient(s), "lv-open", closed=False)


def atrium_open(size: float = 1.5, r_short: float = 7.0, r_long: float = 14.0, cut: float = 2.0,
                lv_base: float = -6.0, gap: float = 3.0, tilt: float = 8.0, shift_z: float = 1.0,
                ring_points: int = 0) -> Surface:
    """Open atrium facing lv-open: an ellipsoid (radii r_long along x, r_short) with
    its apex at −x, cut by the plane at distance ``cut`` from its centre towards +x;
    that ring is placed at x = lv_base − gap, tilted by ``tilt`` degrees about y
    through the ring centre and shifted by shift_z along z; tag 2."""
    _positive("atrium-open", size=size, r_short=r_short, r_long=r_long, gap=gap)
    if not (-r_long < cut < r_long):
        raise InputError(f"sample atrium-open: cut {cut} must lie inside the ellipsoid (|cut| < r_long = {r_long})")
    if ring_points and ring_points < 8:
        raise InputError("sample atrium-open: ring_points must be 0 (automatic) or at least 8")
    # build with the apex at +x (cut plane at x = -cut), then mirror x -> -x
    s = _open_ellipsoid("atrium-open", size, (r_long, r_short, r_short), -cut, 2, ring_points)
    p = s.points.copy()
    p[:, 0] = -p[:, 0]                       # ring now at x = +cut, apex at -r_long
    p[:, 0] += (lv_base - gap) - cut         # ring plane at x = lv_base - gap
    centre = np.array([lv_base - gap, 0.0, 0.0])
    a = np.radians(-tilt)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    p = (p - centre) @ rot.T + centre
    p[:, 2] += shift_z
    s.points = p
    s.triangles = s.triangles[:, [0, 2, 1]]
    return _check(_orient(s), "atrium-open", closed=False)


# ----------------------------------------------------------------------- BiV

def _biv_geometry(name, size, base_z, lv_radius_x, lv_radius_y, lv_radius_z, lv_wall_thickness, rv_offset_x,
                  rv_radius_x, rv_radius_y, rv_radius_z, rv_wall_thickness):
    """Checked radii and centres of the four ellipsoids of the BiV samples."""
    _positive(name, size=size, lv_radius_x=lv_radius_x, lv_radius_y=lv_radius_y, lv_radius_z=lv_radius_z,
              lv_wall_thickness=lv_wall_thickness, rv_radius_x=rv_radius_x, rv_radius_y=rv_radius_y,
              rv_radius_z=rv_radius_z, rv_wall_thickness=rv_wall_thickness)
    lv_epi_r = np.array([lv_radius_x, lv_radius_y, lv_radius_z], float)
    rv_epi_r = np.array([rv_radius_x, rv_radius_y, rv_radius_z], float)
    lv_endo_r = lv_epi_r - lv_wall_thickness
    rv_endo_r = rv_epi_r - rv_wall_thickness
    if (lv_endo_r <= 0).any() or (rv_endo_r <= 0).any():
        raise InputError(f"sample {name}: a wall thickness is not smaller than the radii")
    if not (-lv_endo_r[2] < base_z < lv_endo_r[2] and -rv_endo_r[2] < base_z < rv_endo_r[2]):
        raise InputError(f"sample {name}: base_z {base_z} must cut both endocardia")
    return lv_epi_r, rv_epi_r, lv_endo_r, rv_endo_r, (0.0, 0.0, 0.0), (float(rv_offset_x), 0.0, 0.0)


def biv_wall(size: float = 3.0, base_z: float = 12.0, lv_radius_x: float = 25.0, lv_radius_y: float = 24.0,
             lv_radius_z: float = 50.0, lv_wall_thickness: float = 6.0, rv_offset_x: float = 12.0,
             rv_radius_x: float = 35.0, rv_radius_y: float = 26.0, rv_radius_z: float = 47.0,
             rv_wall_thickness: float = 3.5) -> Surface:
    """Biventricular wall, closed (long axis z, apex −z, base plane z = base_z):
    (LV epi ∪ RV epi) − LV endo − (RV endo − LV epi); radii are the epicardial
    ones, the endocardia are thinner by the wall thicknesses.  Tags 1 EPI, 2 BASE,
    3 LV endocardium, 4 RV endocardium (septal side included)."""
    name = "biv-wall"
    lv_epi_r, rv_epi_r, lv_endo_r, rv_endo_r, lv_c, rv_c = _biv_geometry(
        name, size, base_z, lv_radius_x, lv_radius_y, lv_radius_z, lv_wall_thickness, rv_offset_x,
        rv_radius_x, rv_radius_y, rv_radius_z, rv_wall_thickness)
    with _gmsh_model(name, size) as gmsh:
        occ = gmsh.model.occ
        lv_epi = _ellipsoid(occ, lv_c, lv_epi_r, 2)
        rv_epi = _ellipsoid(occ, rv_c, rv_epi_r, 2)
        lv_endo = _ellipsoid(occ, lv_c, lv_endo_r, 2)
        rv_endo = _ellipsoid(occ, rv_c, rv_endo_r, 2)
        lv_epi2 = _ellipsoid(occ, lv_c, lv_epi_r, 2)
        rv_cav, _ = occ.cut([(3, rv_endo)], [(3, lv_epi2)])
        epi, _ = occ.fuse([(3, lv_epi)], [(3, rv_epi)])
        wall, _ = occ.cut(epi, [(3, lv_endo)] + rv_cav)
        big = 4 * float(max(lv_epi_r.max(), rv_epi_r.max()) + abs(rv_offset_x))
        box = _halfspace_box(occ, 2, base_z, False, big)
        occ.cut(wall, [(3, box)])
        occ.synchronize()
        _generate(gmsh)

        def classify(p):
            levels = {BIV_BASE: p[:, 2] - base_z, BIV_LV_ENDO: _ell_level(p, lv_c, lv_endo_r),
                      BIV_RV_ENDO: _ell_level(p, rv_c, rv_endo_r), -1: _ell_level(p, lv_c, lv_epi_r),
                      BIV_EPI: _ell_level(p, rv_c, rv_epi_r)}
            t = _closest(p, levels)
            if t == -1:  # on the LV epicardium: septum (inside the RV cavity) or free epicardium
                inside = np.mean(_ell_level(p, rv_c, rv_endo_r) < 0)
                t = BIV_RV_ENDO if inside > 0.5 else BIV_EPI
            return t
        s = _extract(gmsh, classify)
    return _check(_orient(s), name, closed=True)


_BIV_DEFAULTS = dict(size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0,
                     lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0,
                     rv_radius_z=47.0, rv_wall_thickness=3.5)


def _biv_closed(which: str, size, base_z, lv_radius_x, lv_radius_y, lv_radius_z, lv_wall_thickness, rv_offset_x,
                rv_radius_x, rv_radius_y, rv_radius_z, rv_wall_thickness) -> Surface:
    """One closed surface of biv-wall's three: the epicardial envelope (LV epi ∪ RV
    epi), the LV cavity (LV endo) or the RV cavity (RV endo − LV epi), each cut at
    the base plane and closed there by a flat cap.  Normals out of the enclosed
    volume."""
    name = f"biv-{which}"
    lv_epi_r, rv_epi_r, lv_endo_r, rv_endo_r, lv_c, rv_c = _biv_geometry(
        name, size, base_z, lv_radius_x, lv_radius_y, lv_radius_z, lv_wall_thickness, rv_offset_x,
        rv_radius_x, rv_radius_y, rv_radius_z, rv_wall_thickness)
    body, cap = {"epi": (BIV_EPI, EPI_CAP), "lv-endo": (BIV_LV_ENDO, BIV_LV_CAP),
                 "rv-endo": (BIV_RV_ENDO, BIV_RV_CAP)}[which]
    with _gmsh_model(name, size) as gmsh:
        occ = gmsh.model.occ
        if which == "epi":
            solid, _ = occ.fuse([(3, _ellipsoid(occ, lv_c, lv_epi_r, 2))], [(3, _ellipsoid(occ, rv_c, rv_epi_r, 2))])
        elif which == "lv-endo":
            solid = [(3, _ellipsoid(occ, lv_c, lv_endo_r, 2))]
        else:
            solid, _ = occ.cut([(3, _ellipsoid(occ, rv_c, rv_endo_r, 2))], [(3, _ellipsoid(occ, lv_c, lv_epi_r, 2))])
        big = 4 * float(max(lv_epi_r.max(), rv_epi_r.max()) + abs(rv_offset_x))
        occ.cut(solid, [(3, _halfspace_box(occ, 2, base_z, False, big))])
        occ.synchronize()
        _generate(gmsh)

        def classify(p):
            return cap if np.abs(p[:, 2] - base_z).max() < 1e-6 * big else body
        s = _extract(gmsh, classify)
    return _check(_orient(s), name, closed=True)


def biv_epi(size: float = 3.0, base_z: float = 12.0, lv_radius_x: float = 25.0, lv_radius_y: float = 24.0,
            lv_radius_z: float = 50.0, lv_wall_thickness: float = 6.0, rv_offset_x: float = 12.0,
            rv_radius_x: float = 35.0, rv_radius_y: float = 26.0, rv_radius_z: float = 47.0,
            rv_wall_thickness: float = 3.5) -> Surface:
    """Closed biventricular epicardium (LV epi ∪ RV epi below the base): tags 1 EPI,
    102 base cap; the same parameters as biv-wall (biv-wall = biv-epi − biv-lv-endo − biv-rv-endo)."""
    return _biv_closed("epi", **{k: v for k, v in locals().items()})


def biv_lv_endo(size: float = 3.0, base_z: float = 12.0, lv_radius_x: float = 25.0, lv_radius_y: float = 24.0,
                lv_radius_z: float = 50.0, lv_wall_thickness: float = 6.0, rv_offset_x: float = 12.0,
                rv_radius_x: float = 35.0, rv_radius_y: float = 26.0, rv_radius_z: float = 47.0,
                rv_wall_thickness: float = 3.5) -> Surface:
    """Closed LV cavity of biv-wall: tags 3 LV endocardium, 103 LV base cap."""
    return _biv_closed("lv-endo", **{k: v for k, v in locals().items()})


def biv_rv_endo(size: float = 3.0, base_z: float = 12.0, lv_radius_x: float = 25.0, lv_radius_y: float = 24.0,
                lv_radius_z: float = 50.0, lv_wall_thickness: float = 6.0, rv_offset_x: float = 12.0,
                rv_radius_x: float = 35.0, rv_radius_y: float = 26.0, rv_radius_z: float = 47.0,
                rv_wall_thickness: float = 3.5) -> Surface:
    """Closed RV cavity of biv-wall (crescent-shaped base cap): tags 4 RV endocardium, 104 RV base cap."""
    return _biv_closed("rv-endo", **{k: v for k, v in locals().items()})


def lv_endo_open(size: float = 2.5, r_endo_short: float = 8.0, r_endo_long: float = 20.0,
                 r_epi_short: float = 12.0, r_epi_long: float = 24.0, base: float = -6.0) -> Surface:
    """The ENDO triangles (tag 6) of lv-wall with the same parameters: an open LV
    endocardium with one ring at x = base, its vertices exactly lv-wall's; normals
    out of the blood pool."""
    w = lv_wall(size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base)
    tris = w.triangles[w.tags == LV_ENDO]
    used, inv = np.unique(tris, return_inverse=True)
    s = Surface(w.points[used], inv.reshape(-1, 3), np.full(len(tris), LV_ENDO, np.int32))
    return _check(_orient(s), "lv-endo-open", closed=False)


def _volume_sample(name: str, wall: Surface, size: float, volume_tag: int):
    """Conforming tetrahedra (gmsh, one thread: deterministic) of a closed sample
    wall: the wall's triangles and tags kept exactly on the boundary."""
    from ..validate import ensure
    from ..algorithms.tetrahedral_meshing import tetmesh

    m, _, _ = tetmesh(wall, size, None, "conforming", volume_tag, threads=1)
    ensure(m, ["conforming"])
    m.field_data["sample"] = name
    return m


def lv_tets(size: float = 2.5, r_endo_short: float = 8.0, r_endo_long: float = 20.0,
            r_epi_short: float = 12.0, r_epi_long: float = 24.0, base: float = -6.0):
    """Tetrahedral LV myocardium: lv-wall meshed conformingly; tetrahedra tag 8
    MYOCARDIUM, boundary triangles 5 BASE, 6 ENDO, 7 EPI (lv-wall's, exactly)."""
    wall = lv_wall(size, r_endo_short, r_endo_long, r_epi_short, r_epi_long, base)
    return _volume_sample("lv-tets", wall, size, LV_MYOCARDIUM)


def biv_tets(size: float = 3.0, base_z: float = 12.0, lv_radius_x: float = 25.0, lv_radius_y: float = 24.0,
             lv_radius_z: float = 50.0, lv_wall_thickness: float = 6.0, rv_offset_x: float = 12.0,
             rv_radius_x: float = 35.0, rv_radius_y: float = 26.0, rv_radius_z: float = 47.0,
             rv_wall_thickness: float = 3.5):
    """Tetrahedral biventricular myocardium: biv-wall meshed conformingly;
    tetrahedra tag 100, boundary triangles 1 EPI, 2 BASE, 3 LV endo, 4 RV endo."""
    wall = biv_wall(**{k: v for k, v in locals().items()})
    return _volume_sample("biv-tets", wall, size, BIV_MYOCARDIUM)


def heart(size: float = 3.0) -> Surface:
    """Multi-chamber heart as template meshes give it: seven separate closed surfaces
    that touch and overlap (as in whole-heart atlases), tagged in the MMWHS label
    order 1 LV myocardium (a truncated thick shell, open at the base like a
    segmented wall, closed there by its base annulus), 2 LA, 3 LV blood pool, 4 RA,
    5 RV blood pool, 6 ascending aorta, 7 pulmonary artery.  Long axis z, apex at
    −z, base near z = 0.  Each surface is closed, manifold and outward; the structures intersect one
    another, so the sample fails the self-intersection check on purpose."""
    _positive("heart", size=size)
    rot = np.radians
    parts = [  # tag, kind, centre, radii / (radius, length), rotation about x (deg)
        (HEART_LV, "ellipsoid", (0.0, 0.0, -35.0), (19.5, 19.5, 40.0), 0.0),
        (HEART_RV, "ellipsoid", (24.0, -4.0, -30.0), (15.0, 22.0, 36.0), 0.0),
        (HEART_LA, "ellipsoid", (-6.0, 8.0, 16.0), (20.0, 17.0, 15.0), 0.0),
        (HEART_RA, "ellipsoid", (30.0, 8.0, 12.0), (17.0, 16.0, 18.0), 0.0),
        (HEART_AORTA, "cylinder", (2.0, -8.0, 0.0), (12.0, 55.0), -12.0),
        (HEART_PA, "cylinder", (22.0, -22.0, 0.0), (11.0, 45.0), -25.0),
    ]
    with _gmsh_model("heart", size) as gmsh:
        occ = gmsh.model.occ
        owner = {}
        for tag, kind, c, r, tilt in parts:
            if kind == "ellipsoid":
                v = _ellipsoid(occ, c, r, 2)
            else:
                v = occ.addCylinder(c[0], c[1], c[2], 0.0, 0.0, r[1], r[0])
                if tilt:
                    occ.rotate([(3, v)], *c, 1.0, 0.0, 0.0, rot(tilt))
            owner[v] = tag
        myo_epi = _ellipsoid(occ, (0.0, 0.0, -35.0), (26.0, 26.0, 46.0), 2)
        myo_endo = _ellipsoid(occ, (0.0, 0.0, -35.0), (19.0, 19.0, 39.0), 2)
        myo, _ = occ.cut([(3, myo_epi)], [(3, myo_endo)])
        box = _halfspace_box(occ, 2, -8.0, False, 200.0)
        myo, _ = occ.cut(myo, [(3, box)])
        for _, v in myo:
            owner[v] = HEART_LV_MYO
        occ.synchronize()
        face_tag = {}
        for v, tag in owner.items():
            for _, f in gmsh.model.getBoundary([(3, v)], oriented=False):
                face_tag[abs(f)] = tag
        _generate(gmsh)
        s = _extract(gmsh, None, face_tag)
    return _check(_orient(s), "heart", closed=True, defects=("no_self_intersections",))


# ---------------------------------------------------------------- tube, shell

def tube(size: float = 2.0, radius: float = 12.5, length: float = 30.0) -> Surface:
    """Open tube (aortic root): a cylinder of the given radius along z from z = 0
    to z = length, two boundary rings, normals pointing away from the axis; tag 1.
    Structured mesh of near-equilateral triangles (rows staggered by half a step)."""
    _positive("tube", size=size, radius=radius, length=length)
    nt = max(8, int(round(2 * np.pi * radius / size)))
    h = 2 * np.pi * radius / nt * np.sqrt(3) / 2
    nz = max(1, int(round(length / h)))
    j = np.arange(nz + 1)
    i = np.arange(nt)
    theta = 2 * np.pi * (i[None, :] + 0.5 * (j[:, None] % 2)) / nt
    z = np.broadcast_to((length * j / nz)[:, None], theta.shape)
    pts = np.stack([radius * np.cos(theta), radius * np.sin(theta), z], -1).reshape(-1, 3)
    vid = (j[:, None] * nt + i[None, :])
    a, b = vid[:-1], np.roll(vid[:-1], -1, axis=1)      # row j
    c, d = vid[1:], np.roll(vid[1:], -1, axis=1)        # row j+1
    even = (j[:-1] % 2 == 0)[:, None]
    # even rows: the upper row is shifted by +half a step; odd rows: lower row shifted
    t1 = np.where(even[..., None], np.stack([a, b, c], -1), np.stack([a, d, c], -1))
    t2 = np.where(even[..., None], np.stack([b, d, c], -1), np.stack([a, b, d], -1))
    tris = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    s = Surface(pts, tris, np.ones(len(tris), np.int32))
    return _check(_orient(s), "tube", closed=False)


def cubed_sphere(radius: float, size: float, centre=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Structured sphere mesh: the six faces of a cube on an equiangular grid
    projected to the sphere, each quad split along its shorter diagonal.  No poles,
    so no slivers (min quality ≈ 0.6), deterministic; edge ≈ size.  Outward."""
    n = max(2, int(round(0.5 * np.pi * radius / size)))
    a = np.tan(np.linspace(-np.pi / 4, np.pi / 4, n + 1))
    u, v = np.meshgrid(a, a, indexing="ij")
    one = np.ones_like(u)
    faces = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            q = np.empty(u.shape + (3,))
            q[..., axis] = sign * one
            # (b, c) right-handed with the outward axis: b x c = sign * e_axis
            b, c = (axis + 1) % 3, (axis + 2) % 3
            q[..., b] = u
            q[..., c] = v * sign
            faces.append(q)
    grid = np.stack(faces)                                   # (6, n+1, n+1, 3)
    pts = grid.reshape(-1, 3)
    pts = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    ids = np.arange(len(pts)).reshape(6, n + 1, n + 1)
    p00, p10 = ids[:, :-1, :-1].ravel(), ids[:, 1:, :-1].ravel()
    p11, p01 = ids[:, 1:, 1:].ravel(), ids[:, :-1, 1:].ravel()
    d1 = np.linalg.norm(pts[p00] - pts[p11], axis=1)
    d2 = np.linalg.norm(pts[p10] - pts[p01], axis=1)
    short1 = (d1 <= d2)[:, None]
    t1 = np.where(short1, np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
    t2 = np.where(short1, np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
    tris = np.concatenate([t1, t2])
    # merge the vertices the cube faces share (exactly equal after projection up to rounding)
    key = np.round(pts * (1 << 20)).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)                    # keep the first-seen order (deterministic)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    pts = pts[first[order]] * float(radius) + np.asarray(centre, float)
    tris = rank[inv.reshape(-1)][tris]
    return pts, tris


def shell(size: float = 1.5, inner_radius: float = 10.0, outer_radius: float = 12.0,
          offset: float = 0.0) -> Surface:
    """Thick spherical shell as one closed two-component surface: the outer sphere
    (centre 0, tag 2, normals outward) and the inner sphere (centre (offset,0,0),
    tag 1, normals towards its centre = out of the wall material).  The wall is
    outer_radius − inner_radius thick, thinner by offset on the +x side.
    Structured (cubed-sphere) meshes."""
    _positive("shell", size=size, inner_radius=inner_radius, outer_radius=outer_radius)
    if not abs(offset) + inner_radius < outer_radius:
        raise InputError("sample shell: the inner sphere must lie inside the outer one "
                         "(|offset| + inner_radius < outer_radius)")
    po, to = cubed_sphere(outer_radius, size)
    pi, ti = cubed_sphere(inner_radius, size, (float(offset), 0.0, 0.0))
    s = Surface(np.vstack([po, pi]), np.vstack([to, ti[:, [0, 2, 1]] + len(po)]),
                np.concatenate([np.full(len(to), SHELL_OUTER, np.int32), np.full(len(ti), SHELL_INNER, np.int32)]))
    from ..kernels import topology

    n, lab = topology.triangle_components(s.n_points, s.triangles)
    vols = topology.component_signed_volumes(s.points, s.triangles, lab, n)
    if n != 2 or not (vols[lab[0]] > 0 > vols[lab[-1]]):
        raise MeshError("sample shell: the spheres are not oriented as the wall's boundary")
    vol = topology.signed_volume(s.points, s.triangles)
    expect = 4.0 / 3.0 * np.pi * (outer_radius ** 3 - inner_radius ** 3)
    if not (0.9 * expect < vol < 1.01 * expect):
        raise MeshError(f"sample shell: wall volume {vol:.6g} differs from {expect:.6g}")
    return _check(s, "shell", closed=True)

