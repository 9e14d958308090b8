"""Element-count estimates, checked before a mesher starts (every command that meshes does).

A size that would need billions of elements used to run until memory was gone
(``remesh --size 1e-6``: 4–6 GB in a minute, no output).  Each command that takes a
size estimates the count first and refuses more than ``--max-elements`` with exit 2.

The estimates assume near-equilateral elements of edge ``h``:

* a triangle of edge h has area √3/4 h², so a surface of area A needs about
  ``4/√3 · A / h²`` triangles (:func:`surface_elements`);
* a regular tetrahedron of edge h has volume h³ / (6√2), so a volume V needs about
  ``6√2 · V / h³`` tetrahedra (:func:`volume_elements`).

With a size field (one h per point) the density 1/h² (1/h³) is averaged, weighted by
area, instead of using one h.  Measured meshers make 0.5–1.5 × these numbers, which
is what a guard against 10⁹ elements needs.

API (simple on purpose; other modules call it, e.g. tetmesh's automatic size)::

    n = surface_elements(area, h)                 # h: a number or per-triangle array
    n = volume_elements(volume, h)
    n = estimate_surface(surface, size=None, size_values=None)    # a Surface
    n = estimate_volume(surface, size=None, size_values=None)     # a closed Surface
    check_budget(n, max_elements, "remesh at --size 1e-06", path) # InputError if n > max
"""

from __future__ import annotations

import math
from typing import Annotated

import typer

from .errors import InputError

#: the default of ``--max-elements``: 50 million (a 1.7M-tet mesh takes ~3 GB to make)
DEFAULT_MAX_ELEMENTS = 50_000_000

# numpy is imported by the functions: ``cardiomesh --help`` loads this module (the plugins'
# --max-elements) and needs no numpy
TRIANGLES_PER_AREA = 4.0 / math.sqrt(3.0)  # per h²
TETS_PER_VOLUME = 6.0 * math.sqrt(2.0)  # per h³

MaxElements = Annotated[int, typer.Option(
    "--max-elements", min=1,
    help="Refuse to start when the estimated element count (triangles, tetrahedra or "
         "hexahedra, from the area/volume and the size) exceeds this number.")]


def surface_elements(area, h) -> float:
    """Triangles of edge ``h`` that tile ``area`` (``area`` and ``h`` may be per-triangle arrays)."""
    import numpy as np
    area = np.asarray(area, np.float64)
    h = np.asarray(h, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = float(np.sum(area / (h * h)) * TRIANGLES_PER_AREA)
    return n if np.isfinite(n) else float("inf")


def volume_elements(volume, h) -> float:
    """Tetrahedra of edge ``h`` that fill ``volume`` (arrays: summed)."""
    import numpy as np
    volume = np.asarray(volume, np.float64)
    h = np.asarray(h, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = float(np.sum(np.abs(volume) / (h * h * h)) * TETS_PER_VOLUME)
    return n if np.isfinite(n) else float("inf")


def _per_triangle(surface, size, size_values):
    """h per triangle: the constant, the mean of the triangle's point values, or (neither)
    the surface's own mean edge length per triangle."""
    import numpy as np
    t = surface.triangles
    if size_values is not None:
        return np.asarray(size_values, np.float64).reshape(-1)[t].mean(axis=1)
    if size is not None:
        return np.full(len(t), float(size))
    p = surface.points
    e = (np.linalg.norm(p[t[:, 0]] - p[t[:, 1]], axis=1) + np.linalg.norm(p[t[:, 1]] - p[t[:, 2]], axis=1)
         + np.linalg.norm(p[t[:, 2]] - p[t[:, 0]], axis=1)) / 3.0
    return e


def estimate_surface(surface, size: float | None = None, size_values=None) -> float:
    """Triangles a remeshing of ``surface`` at ``size`` (or the point sizes
    ``size_values``) makes."""
    from .kernels.topology import triangle_areas

    return surface_elements(triangle_areas(surface.points, surface.triangles),
                            _per_triangle(surface, size, size_values))


def estimate_volume(surface, size: float | None = None, size_values=None) -> float:
    """Tetrahedra that fill the closed ``surface`` at ``size`` (or with the point sizes
    ``size_values``, whose area-weighted mean density 1/h³ is used), plus nothing for
    the boundary (its triangles are ~ h/size of the count)."""
    import numpy as np
    from .kernels.topology import signed_volume, triangle_areas

    vol = abs(signed_volume(surface.points, surface.triangles))
    h = _per_triangle(surface, size, size_values)
    a = triangle_areas(surface.points, surface.triangles)
    with np.errstate(divide="ignore", invalid="ignore"):
        density = float(np.sum(a / h ** 3) / max(float(a.sum()), 1e-300))  # mean of 1/h³
    n = vol * density * TETS_PER_VOLUME
    return float(n) if np.isfinite(n) else float("inf")


def check_budget(estimate: float, max_elements: int, what: str, path=None) -> None:
    """Exit 2 (InputError naming ``path``) when ``estimate`` exceeds ``max_elements``."""
    import numpy as np
    if not estimate <= max_elements:  # also inf / nan
        shown = "more than 10^300" if not np.isfinite(estimate) else f"about {estimate:.3g}"
        raise InputError(f"{what} would make {shown} elements, more than --max-elements {max_elements}", path,
                         hint="use a larger size, or raise --max-elements if the machine has the memory")
