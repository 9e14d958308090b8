"""The geometries ``cardiomesh sample NAME`` writes: one registry, three groups.

* :mod:`.parametric` — idealised shapes (gmsh OpenCASCADE): LV wall and its
  closed epi/endo pair, LV and atrium open for connection, bi-ventricular wall and
  its three closed surfaces, tube, shell, a multi-chamber heart, and tagged
  tetrahedral meshes of the LV and BiV walls.
* :mod:`.segmentation` — what CT/MR segmentations give: voxel masks turned into
  surfaces by marching cubes (staircase), planar valve caps with jagged borders,
  and the defects real data has (each sample says which).

Every sample is deterministic: the same name and parameters give the same bytes.
Heavy libraries (gmsh, vtk, igl) are imported inside the generators, and the
generators (with numpy) on first use of a sample: names, descriptions and parameter
help come from a text catalog (``_CATALOG``), so ``cardiomesh --help`` loads none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..errors import InputError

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

def _registry() -> dict:
    """The samples with their generators (imports them, and numpy)."""
    from .common import (BIV_BASE, BIV_EPI, BIV_LV_CAP, BIV_LV_ENDO, BIV_MYOCARDIUM, BIV_RV_CAP, BIV_RV_ENDO,
                         ENDO_CAP, EPI_CAP, HEART_AORTA, HEART_LA, HEART_LV, HEART_LV_MYO, HEART_PA, HEART_RA,
                         HEART_RV, LV_BASE, LV_ENDO, LV_EPI, LV_MYOCARDIUM, SHELL_INNER, SHELL_OUTER, Sample)
    from .parametric import (atrium_open, biv_epi, biv_lv_endo, biv_rv_endo, biv_tets, biv_wall, heart, lv_endo,
                             lv_endo_open, lv_epi, lv_open, lv_tets, lv_wall, shell, tube)
    from .segmentation import SEGMENTATION_SAMPLES

    return {s.name: s for s in [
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


#: what ``cardiomesh sample`` lists (NAME -> the rest of :func:`describe`'s line) and the
#: segmentation samples' parameter help, kept as text here: listing the commands
#: (``cardiomesh --help`` imports every plugin, and ``sample`` builds its help from
#: these) then loads no generator and no numpy (~50 ms of every ``--help``).
#: tests/test_sample_catalog.py checks both against the generators and prints the
#: lines to paste here when a sample changes.
_CATALOG: dict[str, str] = {
    'lv-wall':
        'LV myocardium, truncated ellipsoidal shell (apex +x, flat base); closed; tags 5 BASE, 6 ENDO, 7 EPI; parameters size=2.5, r_endo_short=8.0, r_endo_long=20.0, r_epi_short=12.0, r_epi_long=24.0, base=-6.0',
    'lv-endo':
        "closed LV endocardium poking out through lv-epi's base cap (pair with lv-epi); closed; tags 6 ENDO, 101 endo cap; parameters size=2.5, r_endo_short=8.0, r_endo_long=20.0, r_epi_short=12.0, r_epi_long=24.0, base=-6.0, endo_extension=3.0",
    'lv-epi':
        'closed LV epicardium with a flat base cap (pair with lv-endo); closed; tags 7 EPI, 102 epi cap; parameters size=2.5, r_endo_short=8.0, r_endo_long=20.0, r_epi_short=12.0, r_epi_long=24.0, base=-6.0, endo_extension=3.0',
    'lv-endo-open':
        "open LV endocardium: lv-wall's ENDO triangles, one ring at the base; open; tags 6 ENDO; parameters size=2.5, r_endo_short=8.0, r_endo_long=20.0, r_epi_short=12.0, r_epi_long=24.0, base=-6.0",
    'lv-tets':
        'tetrahedral LV myocardium (lv-wall meshed conformingly, its triangles kept); volume mesh; closed; tags 5 BASE, 6 ENDO, 7 EPI, 8 MYOCARDIUM; parameters size=2.5, r_endo_short=8.0, r_endo_long=20.0, r_epi_short=12.0, r_epi_long=24.0, base=-6.0',
    'lv-open':
        'open LV endocardium, one ring at the base (pair with atrium-open); open; tags 1 LV; parameters size=2.0, r_short=8.0, r_long=20.0, base=-6.0, ring_points=0',
    'atrium-open':
        'open atrium facing lv-open across a gap, tilted (pair with lv-open); open; tags 2 atrium; parameters size=1.5, r_short=7.0, r_long=14.0, cut=2.0, lv_base=-6.0, gap=3.0, tilt=8.0, shift_z=1.0, ring_points=0',
    'biv-wall':
        'biventricular wall (apex -z, base z = base_z); closed; tags 1 EPI, 2 BASE, 3 LV endo, 4 RV endo; parameters size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0, lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0, rv_radius_z=47.0, rv_wall_thickness=3.5',
    'biv-epi':
        "closed biventricular epicardium with a flat base cap (biv-wall's envelope); closed; tags 1 EPI, 102 base cap; parameters size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0, lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0, rv_radius_z=47.0, rv_wall_thickness=3.5",
    'biv-lv-endo':
        'closed LV cavity of biv-wall with a flat base cap; closed; tags 3 LV endo, 103 LV cap; parameters size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0, lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0, rv_radius_z=47.0, rv_wall_thickness=3.5',
    'biv-rv-endo':
        'closed RV cavity of biv-wall with a crescent-shaped base cap; closed; tags 4 RV endo, 104 RV cap; parameters size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0, lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0, rv_radius_z=47.0, rv_wall_thickness=3.5',
    'biv-tets':
        'tetrahedral biventricular myocardium (biv-wall meshed conformingly); volume mesh; closed; tags 1 EPI, 2 BASE, 3 LV endo, 4 RV endo, 100 MYOCARDIUM; parameters size=3.0, base_z=12.0, lv_radius_x=25.0, lv_radius_y=24.0, lv_radius_z=50.0, lv_wall_thickness=6.0, rv_offset_x=12.0, rv_radius_x=35.0, rv_radius_y=26.0, rv_radius_z=47.0, rv_wall_thickness=3.5',
    'heart':
        'multi-chamber heart: seven closed chamber and vessel surfaces that touch and overlap; closed; tags 1 LV myocardium, 2 LA, 3 LV, 4 RA, 5 RV, 6 aorta, 7 pulmonary artery; defects on purpose: no_self_intersections; parameters size=3.0',
    'tube':
        'open tube (aortic root) along z, two rings; open; tags 1 wall; parameters size=2.0, radius=12.5, length=30.0',
    'shell':
        'thick spherical shell, two components (inner normals inward); closed; tags 1 internal, 2 external; parameters size=1.5, inner_radius=10.0, outer_radius=12.0, offset=0.0',
    'seg-lv-cavity':
        'segmentation-like LV cavity: voxel-mask ellipsoid (apex -z) by flying edges, staircase partly smoothed, mitral and aortic orifices closed by planar caps with jagged borders (sharp crease); closed; tags 1 cavity wall, 10 mitral cap, 11 aortic cap; parameters voxel=1.0, smoothing=10, semi_axis_x=18.0, semi_axis_y=16.0, semi_axis_z=28.0, cone_caps=0.0',
    'seg-heart':
        'segmentation-like heart: label mask of ellipsoids, one flying-edges surface per label; touching chambers share triangles (duplicates, non-manifold edges); closed; tags 1 LV myocardium, 2 LA, 3 LV, 4 RA, 5 RV; defects on purpose: no_duplicate_cells, manifold; parameters voxel=1.0, smoothing=5',
    'seg-lv-defects':
        "seg-lv-cavity with the defects of the 'defects' bit mask: 1 coincident vertices (aortic cap unmerged), 2 mitral cap wound opposite, 4 tiny islands (voxel noise), 8 self-intersecting fold, 16 zero-area triangles; open; tags 1 cavity wall, 10 mitral cap, 11 aortic cap; defects on purpose: no_coincident_vertices, closed, oriented, no_islands, no_self_intersections, no_degenerate; parameters voxel=1.0, smoothing=10, defects=31, seed=0, islands=6",
    'seg-lv-nonmanifold':
        'seg-lv-cavity with non-manifold fins (thin closed wedges sharing one wall edge each); closed; tags 1 cavity wall, 10 mitral cap, 11 aortic cap; defects on purpose: manifold; parameters voxel=1.0, smoothing=10, fins=3, fin_height=2.0',
}
_SEGMENTATION_PARAMETER_HELP: dict[str, str] = {
    'voxel': 'segmentation voxel edge length (mm, 0.2-4): the staircase step of the seg-* samples',
    'smoothing': 'Taubin smoothing passes on the seg-* surfaces (count; 0 = the raw voxel staircase)',
    'semi_axis_x': 'seg-lv-cavity ellipsoid semi-axis along x (mm)',
    'semi_axis_y': 'seg-lv-cavity ellipsoid semi-axis along y (mm)',
    'semi_axis_z': 'seg-lv-cavity ellipsoid semi-axis along z, the long axis (mm)',
    'cone_caps': "seg-lv-cavity: 0 = planar caps; > 0 = each orifice closed by a fan from a point this far outside its ring's centroid, as capping by hand makes them (mm, at most 8 voxels)",
    'defects': 'seg-lv-defects bit mask (integer, sum of): 1 coincident vertices, 2 flipped mitral cap, 4 islands, 8 self-intersecting fold, 16 zero-area triangles; 31 = all',
    'seed': 'seg-lv-defects random seed for the island positions (integer)',
    'islands': 'seg-lv-defects number of voxel-noise islands (count, 1-50)',
    'fins': 'seg-lv-nonmanifold number of non-manifold fins (count, 1-20)',
    'fin_height': 'seg-lv-nonmanifold fin height along the normal (mm)',
}
PARAMETER_HELP.update(_SEGMENTATION_PARAMETER_HELP)


class _Samples(Mapping):
    """``SAMPLES``: name -> :class:`~.common.Sample`; the names come from the catalog,
    the samples (and their generators) are loaded on first use."""

    _loaded: dict | None = None

    def _all(self) -> dict:
        if _Samples._loaded is None:
            _Samples._loaded = _registry()
        return _Samples._loaded

    def __getitem__(self, name):
        return self._all()[name]

    def __iter__(self):
        return iter(_CATALOG) if _Samples._loaded is None else iter(_Samples._loaded)

    def __len__(self):
        return len(_CATALOG) if _Samples._loaded is None else len(_Samples._loaded)

    def __contains__(self, name):
        return name in _CATALOG if _Samples._loaded is None else name in _Samples._loaded

    def __repr__(self):
        return f"SAMPLES({', '.join(self)})"


SAMPLES: Mapping = _Samples()


def describe(name: str) -> str:
    """``NAME: summary; kind; closed/open; tags; defects; parameters=defaults``."""
    if name in _CATALOG and _Samples._loaded is None:
        return f"{name}: {_CATALOG[name]}"
    return _describe_live(name)


def _describe_live(name: str) -> str:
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
        if not math.isfinite(x):
            raise InputError(f"sample {name}: parameter {k}={v!r} is not finite")
        if isinstance(defaults[k], int) and not isinstance(defaults[k], bool):
            if not x.is_integer():
                raise InputError(f"sample {name}: parameter {k}={v!r} must be an integer")
            x = int(x)
        out[k] = x
    return out


def generate(name: str, *, staircase: float = 0.0, staircase_smoothing: int = 5, **params):
    """The sample ``name`` with keyword parameters (unknown names: InputError).

    ``staircase`` > 0 (mm) gives a surface sample as a segmentation of voxel edge
    ``staircase`` would: voxelised, by flying edges, ``staircase_smoothing`` Taubin
    passes, tags from the nearest triangle, open rings kept open with jagged borders
    (:func:`.segmentation.staircase`)."""
    resolved = resolve_parameters(name, **params)
    staircase = float(staircase)
    if not math.isfinite(staircase) or staircase < 0:
        raise InputError(f"staircase {staircase!r}: give a voxel edge length in mm (0 = off)")
    if staircase and SAMPLES[name].kind != "surface":
        raise InputError(f"sample {name}: a staircase applies to surface samples only",
                         hint="make the surface sample (lv-wall, biv-wall) staircased, then tetmesh it")
    mesh = SAMPLES[name].function(**resolved)
    if staircase:
        from .segmentation import staircase as _staircase

        mesh = _staircase(mesh, staircase, int(staircase_smoothing))
    return mesh


_GENERATORS = ("lv_wall", "lv_endo", "lv_epi", "lv_open", "lv_endo_open", "lv_tets", "atrium_open", "biv_wall",
               "biv_epi", "biv_lv_endo", "biv_rv_endo", "biv_tets", "heart", "tube", "shell", "cubed_sphere")


def __getattr__(name: str):
    """The generators, ``Sample``, ``MIN_QUALITY`` and the submodules, imported on first use."""
    import importlib

    if name in ("common", "parametric", "segmentation"):
        return importlib.import_module(f"{__name__}.{name}")
    if name in _GENERATORS:
        return getattr(importlib.import_module(f"{__name__}.parametric"), name)
    if name in ("Sample", "MIN_QUALITY"):
        return getattr(importlib.import_module(f"{__name__}.common"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["SAMPLES", "Sample", "generate", "resolve_parameters", "describe", "lv_wall", "lv_endo", "lv_epi", "lv_open",
           "lv_endo_open", "lv_tets", "atrium_open", "biv_wall", "biv_epi", "biv_lv_endo", "biv_rv_endo", "biv_tets",
           "heart", "tube", "shell", "cubed_sphere", "MIN_QUALITY"]
