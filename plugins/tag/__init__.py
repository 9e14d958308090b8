"""cardiomesh tag ...: the surface-tagger (Section 2.2) without a window.

simple-array, clip-array and harmonic-array tag by a point array f and a cut-off
σ (or f computed on the fly as the distance to a reference with
``--distance-to``); connectivity splits each tag into its connected parts; draw
tags the region enclosed by a loop of control points; constant tags everything.

The commands live in :mod:`.arrays` and :mod:`.regions` and share :mod:`.common`;
the entry points name the plugin objects here.
"""

from .arrays import clip_array_plugin, harmonic_array_plugin, simple_array_plugin
from .regions import connectivity_plugin, constant_plugin, draw_plugin

__all__ = ["simple_array_plugin", "clip_array_plugin", "harmonic_array_plugin", "connectivity_plugin",
           "draw_plugin", "constant_plugin"]
