"""Segmentation-like samples: what CT/MR segmentations deliver (voxel masks turned
into surfaces by marching cubes, planar valve caps with jagged borders, and the
defects real data has)."""

from __future__ import annotations

from .common import Sample

#: the registry entries of this group (see :mod:`cardiomesh_cli.samples`)
SEGMENTATION_SAMPLES: list[Sample] = []

#: help text of the parameters the generators of this group add
SEGMENTATION_PARAMETER_HELP: dict[str, str] = {}
