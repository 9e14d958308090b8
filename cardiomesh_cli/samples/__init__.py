"""The geometries ``cardiomesh sample NAME`` writes: one registry, three groups.

* :mod:`.parametric` — idealised shapes (gmsh OpenCASCADE): LV wall and its
  closed epi/endo pair, LV and atrium open for connection, bi-ventricular wall and
  its three closed surfaces, tube, shell, a multi-chamber heart, and tagged
  tetrahedral meshes of the LV and BiV walls.
* :mod:`.segmentation` — what CT/MR segmentations give: voxel masks turned into
  surfaces by marching cubes (staircase), planar valve caps with jagged borders,
  and the defects real data has (each sample says which).

Every sample is deterministic: the same name and parameters give the same bytes.
Heavy libraries (gmsh, vtk, igl) are imported inside the generators.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .common import (BIV_BASE, BIV_EPI, BIV_LV_CAP, BIV_LV_ENDO, BIV_MYOCARDIUM, BIV_RV_CAP, BIV_RV_ENDO, ENDO_CAP,
                     EPI_CAP, HEART_AORTA, HEART_LA, HEART_LV, HEART_LV_MYO, HEART_PA, HEART_RA, HEART_RV, LV_BASE,
                     LV_ENDO, LV_EPI, LV_MYOCARDIUM, MIN_QUALITY, SHELL_INNER, SHELL_OUTER, Sample)
from .parametric import (atrium_open, biv_epi, biv_lv_endo, biv_rv_endo, biv_tets, biv_wall, cubed_sphere, heart,
                         lv_endo, lv_endo_open, lv_epi, lv_open, lv_tets, lv_wall, shell, tube)
from .segmentation import SEGMENTATION_PARAMETER_HELP, SEGMENTATION_SAMPLES

# ------------------------------------------------------------------ registry

PARAMETER_HELP = {
    "size": "target edge length (mm)",
    "r_endo_short": "endocardial short-axis radius (mm)", "r_endo_long": "endocardial long-axis radius (mm)",
    "r_epi_short": "epicardial short-axis radius (mm)", "r_epi_long": "epicardial long-axis radius (mm)",
    "base": "base plane x (mm)", "endo_extension": "how far the endocardium pokes out beyond the base (mm)",
    "r_short": "short-axis radius (mm)", "r_long": "long-axis radius (mm)",
    "ring_points": "points on the boundary ring (0 = from size)",
    "cut": "ring plane distance from the ellipsoid centre (mm)", "lv_base": "the LV ring plane x it faces (mm)",
    "gap": "distance of the ring plane from lv_base (mm)", "tilt": "tilt about y (degrees)",
    "shift_z": "shift along z (mm)", "base_z": "base plane z (mm)",
    "lv_radius_x": "LV epicardial radius x (mm)", "lv_radius_y": "LV epicardial radius y (mm)",
    "lv_radius_z": "LV epicardial radius z (mm)", "lv_wall_thickness": "LV wall thickness (mm)",
    "rv_offset_x": "RV centre x (mm)", "rv_radius_x": "RV epicardial radius x (mm)",
    "rv_radius_y": "RV epicardial radius y (mm)", "rv_radius_z": "RV epicardial radius z (mm)",
    "rv_wall_thickness": "RV wall thickness (mm)",
    "radius": "radius (mm)", "length": "length along z (mm)",
    "inner_radius": "inner sphere radius (mm)", "outer_radius": "outer sphere radius (mm)",
    "offset": "inner sphere centre x (mm): the wall is thinner on the +x side",
}

SAMPLES: dict[str, Sample] = {s.name: s for s in [
    Sample("lv-wall", lv_wall, "LV myocardium, truncated ellipsoidal shell (apex +x, flat base)", True,
           {LV_BASE: "BASE", LV_ENDO: "ENDO", LV_EPI: "EPI"}),
    Sample("lv-endo", lv_endo, "closed LV endocardium poking out through lv-epi's base cap (pair with lv-epi)",
           True, {LV_ENDO: "ENDO", ENDO_CAP: "endo cap"}),
    Sample("lv-epi", lv_epi, "closed LV epicardium with a flat base cap (pair with lv-endo)", True,
           {LV_EPI: "EPI", EPI_CAP: "epi cap"}),
    Sample("lv-endo-open", lv_endo_open, "open LV endocardium: lv-wall's ENDO triangles, one ring at the base",
           False, {LV_ENDO: "ENDO"}),
    Sample("lv-tets", lv_tets, "tetrahedral LV myocardium (lv-wall meshed conformingly, its triangles kept)", True,
           {LV_BASE: "BASE", LV_ENDO: "ENDO", LV_EPI: "EPI", LV_MYOCARDIUM: "MYOCARDIUM"}, kind="volume"),
    Sample("lv-open", lv_open, "open LV endocardium, one ring at the base (pair with atrium-open)", False,
           {1: "LV"}),
    Sample("atrium-open", atrium_open, "open atrium facing lv-open across a gap, tilted (pair with lv-open)",
           False, {2: "atrium"}),
    Sample("biv-wall", biv_wall, "biventricular wall (apex -z, base z = base_z)", True,
           {BIV_EPI: "EPI", BIV_BASE: "BASE", BIV_LV_ENDO: "LV endo", BIV_RV_ENDO: "RV endo"}),
    Sample("biv-epi", biv_epi, "closed biventricular epicardium with a flat base cap (biv-wall's envelope)", True,
           {BIV_EPI: "EPI", EPI_CAP: "base cap"}),
    Sample("biv-lv-endo", biv_lv_endo, "closed LV cavity of biv-wall with a flat base cap", True,
           {BIV_LV_ENDO: "LV endo", BIV_LV_CAP: "LV cap"}),
    Sample("biv-rv-endo", biv_rv_endo, "closed RV cavity of biv-wall with a crescent-shaped base cap", True,
           {BIV_RV_ENDO: "RV endo", BIV_RV_CAP: "RV cap"}),
    Sample("biv-tets", biv_tets, "tetrahedral biventricular myocardium (biv-wall meshed conformingly)", True,
           {BIV_EPI: "EPI", BIV_BASE: "BASE", BIV_LV_ENDO: "LV endo", BIV_RV_ENDO: "RV endo",
            BIV_MYOCARDIUM: "MYOCARDIUM"}, kind="volume"),
    Sample("heart", heart, "multi-chamber heart: seven closed chamber and vessel surfaces that touch and overlap",
           True, {HEART_LV_MYO: "LV myocardium", HEART_LA: "LA", HEART_LV: "LV", HEART_RA: "RA", HEART_RV: "RV",
                  HEART_AORTA: "aorta", HEART_PA: "pulmonary artery"}, defects=("no_self_intersections",)),
    Sample("tube", tube, "open tube (aortic root) along z, two rings", False, {1: "wall"}),
    Sample("shell", shell, "thick spherical shell, two components (inner normals inward)", True,
           {SHELL_INNER: "internal", SHELL_OUTER: "external"}),
    *SEGMENTATION_SAMPLES,
]}
PARAMETER_HELP.update(SEGMENTATION_PARAMETER_HELP)


def describe(name: str) -> str:
    smp = SAMPLES[name]
    params = ", ".join(f"{k}={v}" for k, v in smp.parameters().items())
    tags = ", ".join(f"{k} {v}" for k, v in smp.tags.items())
    kind = "" if smp.kind == "surface" else f"{smp.kind} mesh; "
    defects = f"defects on purpose: {', '.join(smp.defects)}; " if smp.defects else ""
    return (f"{name}: {smp.summary}; {kind}{'closed' if smp.closed else 'open'}; tags {tags}; {defects}"
            f"parameters {params}")


def resolve_parameters(name: str, **params) -> dict[str, float | int]:
    """All parameters of sample ``name``: the defaults updated by ``params``
    (strings or numbers), converted and checked (InputError otherwise)."""
    if name not in SAMPLES:
        raise InputError(f"unknown sample {name!r}", hint="valid names: " + ", ".join(SAMPLES))
    defaults = SAMPLES[name].parameters()
    unknown = [k for k in params if k not in defaults]
    if unknown:
        raise InputError(f"sample {name}: unknown parameter {unknown[0]!r}",
                         hint="parameters: " + ", ".join(defaults))
    out = dict(defaults)
    for k, v in params.items():
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError(f"sample {name}: parameter {k}={v!r} is not a number") from None
        if not np.isfinite(x):
            raise InputError(f"sample {name}: parameter {k}={v!r} is not finite")
        if isinstance(defaults[k], int) and not isinstance(defaults[k], bool):
            if not x.is_integer():
                raise InputError(f"sample {name}: parameter {k}={v!r} must be an integer")
            x = int(x)
        out[k] = x
    return out


def generate(name: str, *, staircase: float = 0.0, staircase_smoothing: int = 5, **params) -> Surface:
    """The sample ``name`` with keyword parameters (unknown names: InputError).

    ``staircase`` > 0 (mm) gives a surface sample as a segmentation of voxel edge
    ``staircase`` would: voxelised, by flying edges, ``staircase_smoothing`` Taubin
    passes, tags from the nearest triangle, open rings kept open with jagged borders
    (:func:`.segmentation.staircase`)."""
    resolved = resolve_parameters(name, **params)
    staircase = float(staircase)
    if not np.isfinite(staircase) or staircase < 0:
        raise InputError(f"staircase {staircase!r}: give a voxel edge length in mm (0 = off)")
    if staircase and SAMPLES[name].kind != "surface":
        raise InputError(f"sample {name}: a staircase applies to surface samples only",
                         hint="make the surface sample (lv-wall, biv-wall) staircased, then tetmesh it")
    mesh = SAMPLES[name].function(**resolved)
    if staircase:
        from .segmentation import staircase as _staircase

        mesh = _staircase(mesh, staircase, int(staircase_smoothing))
    return mesh


__all__ = ["SAMPLES", "Sample", "generate", "resolve_parameters", "describe", "lv_wall", "lv_endo", "lv_epi", "lv_open",
           "lv_endo_open", "lv_tets", "atrium_open", "biv_wall", "biv_epi", "biv_lv_endo", "biv_rv_endo", "biv_tets",
           "heart", "tube", "shell", "cubed_sphere", "MIN_QUALITY"]
