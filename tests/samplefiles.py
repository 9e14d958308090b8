"""The test suite's sample data, made by cardiomesh itself (``cardiomesh sample``).

:func:`make_sample_files` writes every file the tests read into a folder, under
names that say what each one is.  Nothing outside the repository is read: a clone
runs its tests with nothing beside it.  Surfaces are written with their tags in
the cell array ``tag`` (as segmentation tools and vmtk-era files often have them),
so the recognition of the usual tag-array names stays exercised; volume meshes
and the other formats use cardiomesh's defaults.

``FILES`` is the table: file name -> (sample name, parameters, extra ``sample``
options).  Changing a row changes what the tests see; the sample registry and its
tests (``tests/test_sample.py``) say what each sample promises.
"""

from __future__ import annotations

from pathlib import Path

#: file name -> (sample NAME, {parameter: value}, extra command-line options)
FILES: dict[str, tuple[str, dict, tuple[str, ...]]] = {
    # LV ellipsoid: tags 5 BASE, 6 ENDO, 7 EPI (triangles), 8 MYOCARDIUM (tetrahedra)
    "lv_ellipsoid_wall.vtp": ("lv-wall", {}, ("--tags-array", "tag")),
    "lv_ellipsoid_wall.mesh": ("lv-tets", {}, ()),
    "lv_ellipsoid_tets.vtu": ("lv-tets", {}, ()),
    "lv_ellipsoid.msh": ("lv-tets", {}, ()),
    "lv_ellipsoid_endo_open.vtp": ("lv-endo-open", {}, ("--tags-array", "tag")),
    "lv_ellipsoid_endo_closed.vtp": ("lv-endo", {}, ("--tags-array", "tag")),
    "lv_ellipsoid_endo_closed.stl": ("lv-endo", {}, ("--drop-tags",)),
    "lv_ellipsoid_epi_closed.vtp": ("lv-epi", {}, ("--tags-array", "tag")),
    # two rings to connect
    "lv_open_for_atrium.vtp": ("lv-open", {"ring_points": 24}, ("--tags-array", "tag")),
    "atrium_open.vtp": ("atrium-open", {"ring_points": 32}, ("--tags-array", "tag")),
    # bi-ventricular: 1 EPI, 2 BASE, 3 LV endo, 4 RV endo; caps 102/103/104
    "biv_wall.vtp": ("biv-wall", {}, ("--tags-array", "tag")),
    "biv_epi_closed.vtp": ("biv-epi", {}, ("--tags-array", "tag")),
    "biv_lv_endo_closed.vtp": ("biv-lv-endo", {}, ("--tags-array", "tag")),
    "biv_rv_endo_closed.vtp": ("biv-rv-endo", {}, ("--tags-array", "tag")),
    "biv_tets.vtu": ("biv-tets", {}, ()),
    # several overlapping closed structures (a whole-heart template)
    "whole_heart_template.vtp": ("heart", {}, ("--tags-array", "tag")),
}


def make_sample_files(folder: str | Path) -> dict[str, Path]:
    """Write every file of :data:`FILES` into ``folder`` through the real
    ``cardiomesh sample`` command; returns name -> path.  A sample used by
    several rows is generated once per format through the same command (each
    run is deterministic, so the copies agree)."""
    from cardiomesh_cli.cli import main

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for fname, (name, params, extra) in FILES.items():
        path = folder / fname
        args = ["-q", "sample", name, "-o", str(path), *extra]
        for k, v in params.items():
            args += ["-p", f"{k}={v}"]
        code = main(args)
        if code != 0:
            raise RuntimeError(f"cardiomesh {' '.join(args)} exited {code}")
        out[fname] = path
    return out
