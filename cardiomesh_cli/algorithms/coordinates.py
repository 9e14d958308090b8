"""Universal ventricular coordinates (after Bayer, Prassl, Pashaei et al. 2018, Med.
Image Anal. 45:83) as point arrays of a tagged tetrahedral LV or bi-ventricular mesh.

* ``uvc_z`` apico-basal, 0 at the apex and 1 on the base: the Laplace field ψ of
  :mod:`.fibers` (apex 0, base 1).
* ``uvc_rho`` transmural, 0 on the endocardium and 1 on the epicardium (Laplace).  In a
  bi-ventricular mesh the septum belongs to the LV, as in the paper: the RV
  endocardium is split into its septal part (the side facing the LV) and its free
  wall, and the septal part is the LV's "epicardium" (ρ = 1 there); the RV free wall
  runs from 0 on the RV endocardium to 1 on the epicardium.
* ``uvc_v`` transventricular (bi-ventricular only): −1 in the LV (septum included), +1
  in the RV free wall.
* ``uvc_phi`` rotational, in radians in (−π, π]: the angle about the long axis (apex →
  centroid of the base), 0 towards the RV (bi-ventricular) or towards ``reference``.

The septal part of the RV endocardium is where the Laplace field that is 1 on the LV
endocardium and 0 on the epicardium, with the RV endocardium insulated (Neumann),
exceeds ½: the septum is a slab insulated on its RV side, so the field stays near 1
across it, while the RV free wall, between an insulated RV endocardium and the
epicardium, stays near 0.  The sides of the ventricles are split the same way (the
field 1 on the RV free-wall endocardium, 0 on the LV endocardium and the RV septal
surface, epicardium insulated).  Simplifications against the paper: φ is the
geometric angle about the long axis (the paper builds it from Laplace solves between
the septal junctions, per ventricle), and ψ is the Laplace field, not re-parametrised
by arc length.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kernels.topology import unique_sorted
from .fibers import TetLaplace, check_ldrb_input, face_nodes, laplace_fields


def _long_axis(points, apex: int, base_nodes: np.ndarray):
    centre = points[base_nodes].mean(0)
    ax = centre - points[apex]
    L = np.linalg.norm(ax)
    if not L > 0:
        raise InputError("the apex and the base centre coincide: no long axis")
    return points[apex], ax / L


def _reference_direction(axis_dir: np.ndarray, ref) -> np.ndarray:
    if ref is None:   # the global axis least aligned with the long axis
        ref = np.eye(3)[int(np.argmin(np.abs(axis_dir)))]
    ref = np.asarray(ref, np.float64)
    r = ref - (ref @ axis_dir) * axis_dir
    n = np.linalg.norm(r)
    if not n > 1e-12 * max(1.0, np.linalg.norm(ref)):
        raise InputError("the reference direction is parallel to the long axis")
    return r / n


def ventricular_coordinates(mesh, base, endo, epi, rv_endo=(), *, apex_point=None, reference=None, path=None):
    """Point arrays ``uvc_z``, ``uvc_rho``, ``uvc_phi`` (and ``uvc_v``), as a dict, plus the apex id."""
    check_ldrb_input(mesh, base, endo, epi, rv_endo, path)
    lap = TetLaplace(mesh.points, mesh.cells)
    base_n = face_nodes(mesh, base)
    # ψ only (the transmural fields of the fibres are not needed): reuse laplace_fields' apex rule
    fields, apex = laplace_fields(lap, mesh, base, endo, epi, (), apex_point, transmural=not rv_endo)
    out = {"uvc_z": fields["apex_base"]}
    lv_n, epi_n = face_nodes(mesh, endo), face_nodes(mesh, epi)
    P = mesh.points
    o, a = _long_axis(P, apex, base_n)
    if rv_endo:
        rv_n = face_nodes(mesh, rv_endo)
        # split the RV endocardium: septal side (facing the LV) vs free wall
        s = lap.solve(np.concatenate([epi_n, lv_n]), np.concatenate([np.zeros(len(epi_n)), np.ones(len(lv_n))]))
        rv_sept = rv_n[s[rv_n] > 0.5]
        rv_free = rv_n[s[rv_n] <= 0.5]
        if len(rv_free) == 0:
            raise InputError("found no RV free wall: is `rv_endo` the RV endocardium?", path, param="rv_endo")
        rv_free = np.setdiff1d(unique_sorted(rv_free), unique_sorted(np.concatenate([lv_n, epi_n])),
                               assume_unique=True)
        rho = lap.solve(np.concatenate([lv_n, rv_free, epi_n, rv_sept]),
                        np.concatenate([np.zeros(len(lv_n) + len(rv_free)), np.ones(len(epi_n) + len(rv_sept))]))
        side = lap.solve(np.concatenate([lv_n, rv_sept, rv_free]),
                         np.concatenate([np.zeros(len(lv_n) + len(rv_sept)), np.ones(len(rv_free))]))
        out["uvc_rho"] = rho
        out["uvc_v"] = np.where(side > 0.5, 1.0, -1.0)
        rv_centre = P[out["uvc_v"] > 0].mean(0)
        ref = _reference_direction(a, rv_centre - o if reference is None else reference)
    else:
        out["uvc_rho"] = fields["epi"]
        ref = _reference_direction(a, reference)
    d = P - o
    d -= np.outer(d @ a, a)
    e2 = np.cross(a, ref)
    out["uvc_phi"] = np.arctan2(d @ e2, d @ ref)
    return out, apex


def with_coordinates(mesh, coords: dict):
    out = mesh.copy()
    out.point_data.update(coords)
    return out


__all__ = ["compute_coordinates", "ventricular_coordinates", "with_coordinates"]


def compute_coordinates(mesh, base, endo, epi, rv_endo=(), *, apex=None, reference=None, path=None):
    """A copy of ``mesh`` with point arrays uvc_z, uvc_rho, uvc_phi (and uvc_v)."""
    coords, _ = ventricular_coordinates(mesh, list(base), list(endo), list(epi), list(rv_endo or ()),
                                        apex_point=apex, reference=reference, path=path)
    return with_coordinates(mesh, coords)
