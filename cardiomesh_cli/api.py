"""The Python API: the paper's algorithms as functions on meshes, in one place.

Each function takes meshes (:class:`cardiomesh_cli.mesh.Surface`,
:class:`cardiomesh_cli.mesh.VolumeMesh`) and plain parameters and returns meshes
and/or a result record; it checks its parameters with the same checks and
messages as the command (which only turns options into one of these calls and
saves the result).  Importing this module is cheap: each name is imported on
first use (``from cardiomesh_cli import api``, or ``import cardiomesh_cli as cm;
cm.tetmesh(...)``).

==========================  ==========================================  ===========
function                    what                                        paper
==========================  ==========================================  ===========
read, write, sample, check  files, the built-in samples, requirements
connect_surfaces            surface connection of two rings             2.1.1
boolean_connection          join two intersecting closed surfaces       2.1.2
harmonic_connection         deform a template onto a surface's ring     2.1.3
thicken_surface             surface thickening                          2.1.4
tag_*                       the surface tagger                          2.2
extend_arrays               harmonic extension                          2.3.1
surface_thickness           surface thickness                           2.3.2
size_constant/array/combine surface mesh size                           2.3.3
connect_meshes              mesh connection                             2.4.1
refine_mesh                 mesh refinement                             2.4.2
tethex                      tet-hex with refine-by-splitting            2.4.3
tetmesh, remesh, repair,    tetrahedral meshing, remeshing, repair,
cap_rings, transform_mesh,  capping, rigid motions, curvature, rings
surface_curvature, rings
==========================  ==========================================  ===========
"""

from __future__ import annotations

import importlib

_A = "cardiomesh_cli.algorithms."

#: public name -> (module, attribute)
_TABLE: dict[str, tuple[str, str]] = {
    # files, samples, checks
    "read": ("cardiomesh_cli.io", "read_mesh"),
    "write": ("cardiomesh_cli.io", "write_mesh"),
    "sample": ("cardiomesh_cli.samples", "generate"),
    "check": ("cardiomesh_cli.validate", "failures"),
    # 2.1 surface processing
    "connect_surfaces": (_A + "surface_connection", "connect_surfaces"),
    "boolean_connection": (_A + "boolean_connection", "boolean_connection"),
    "harmonic_connection": (_A + "harmonic_connection", "harmonic_connection"),
    "thicken_surface": (_A + "surface_thickening", "thicken_surface"),
    # 2.2 the surface tagger
    "tag_simple_array": (_A + "surface_tagger", "simple_array"),
    "tag_clip_array": (_A + "surface_tagger", "clip_array"),
    "tag_harmonic_array": (_A + "surface_tagger", "harmonic_array"),
    "tag_connectivity": (_A + "surface_tagger", "connectivity"),
    "tag_constant": (_A + "surface_tagger", "constant"),
    "tag_draw": (_A + "surface_tagger", "draw_region"),
    # 2.3 fields on surfaces
    "extend_arrays": (_A + "harmonic_extension", "extend_arrays"),
    "surface_thickness": (_A + "surface_thickness", "surface_thickness"),
    "size_constant": (_A + "surface_mesh_size", "size_constant"),
    "size_array": (_A + "surface_mesh_size", "size_array"),
    "size_combine": (_A + "surface_mesh_size", "size_combine"),
    "surface_curvature": (_A + "curvature", "surface_curvature"),
    # 2.4 volume meshes
    "tetmesh": (_A + "tetrahedral_meshing", "tetmesh"),
    "connect_meshes": (_A + "mesh_connection", "connect_meshes"),
    "refine_mesh": (_A + "mesh_refinement", "refine_mesh"),
    "tethex": (_A + "tet_hex", "tethex"),
    # tools around them
    "remesh": (_A + "remeshing", "remesh_surface"),
    "repair": (_A + "repair", "repair_mesh"),
    "cap_rings": (_A + "capping", "cap_rings"),
    "transform_mesh": (_A + "transform", "transform_mesh"),
    "rings": ("cardiomesh_cli.kernels.rings", "extract_rings"),
    # beyond the paper: fibres and ventricular coordinates on tetrahedral meshes
    "compute_fibers": (_A + "fibers", "compute_fibers"),
    "compute_coordinates": (_A + "coordinates", "compute_coordinates"),
}

__all__ = sorted(_TABLE)


def lazy(name: str) -> str:
    """The API function ``name`` as ``"module:qualname"``: what a plugin declares as its
    ``function`` (:class:`cardiomesh_cli.plugin.Plugin` imports it only when it is
    resolved), so the command line does not import the algorithm (and its tables) when
    it starts.  An unknown name is a KeyError when the plugin module is imported."""
    module, attr = _TABLE[name]
    return f"{module}:{attr}"


def __getattr__(name: str):
    try:
        module, attr = _TABLE[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # next time without the look-up
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
