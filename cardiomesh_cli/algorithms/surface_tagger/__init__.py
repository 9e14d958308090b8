"""The surface-tagger algorithms (Section 2.2) as plain functions on a Surface.

* :func:`simple_array` — tag by the value of f at each triangle's barycentre.
* :func:`clip_array` — exact level-set cut on f = σ (:mod:`cardiomesh_cli.kernels.levelset`).
* :func:`harmonic_array` — steps 1–9: move the vertices of the zig-zag ring onto
  the exact level curve, extend the motion harmonically over a buffer of radius
  ρ, update f, re-tag; same points and triangles as the input.
* :func:`connectivity` — a tag per disconnected part of each tag.
* :func:`draw_region` — the region enclosed by a closed loop of control points
  traced by geodesic (edge-graph) paths.
* :func:`constant` — one tag on the whole (non-excluded) surface.
* :func:`tag_border_curves` — the curves between two tags (ordered polylines).

``exclude`` (tags) everywhere: the algorithm runs on the surface without those
tags, which are merged back untouched (a clip-array cut splits an excluded
triangle only where it shares a cut edge, so the result stays conforming).
"""

from __future__ import annotations

from .arrays import (DEFAULT_INSIDE_TAG, DEFAULT_OUTSIDE_TAG, Curve, active_cells, base_tags, cell_values, chain_edges,
                     check_array, clip_array, connectivity, constant, draw_region, loop_control_points, output_requirements,
                     simple_array, tag_border_curves, tagging_field)
from .harmonic import HarmonicInfo, fixing_point_correction, harmonic_array, level_curve

__all__ = ["simple_array", "clip_array", "harmonic_array", "HarmonicInfo", "connectivity", "constant",
           "draw_region", "tag_border_curves", "Curve", "chain_edges", "level_curve", "cell_values",
           "check_array", "active_cells", "base_tags", "fixing_point_correction", "DEFAULT_INSIDE_TAG",
           "DEFAULT_OUTSIDE_TAG", "tagging_field", "output_requirements", "loop_control_points"]
