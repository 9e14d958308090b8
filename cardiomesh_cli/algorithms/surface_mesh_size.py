"""Surface mesh size (Fedele & Quarteroni, Section 2.3.3): eq. (12)
h = max{m, min{α f^β + γ, M}} from one array, eq. (13) the pointwise minimum of
several terms, and the smoothed copy ĥ."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence
import numpy as np
from ..errors import InputError


# --------------------------------------------------------------------------- mesh size

@dataclass
class SizeTerm:
    """One term of eq. (12): h = max{m, min{α f^β + γ, M}}."""
    array: str
    alpha: float = 1.0
    beta: float = 1.0
    gamma: float = 0.0
    min: float = 0.0
    max: float = float("inf")

    def describe(self) -> str:
        return (f"{self.array}: alpha={self.alpha:g}, beta={self.beta:g}, gamma={self.gamma:g}, "
                f"min={self.min:g}, max={self.max:g}")


SIZE_TERM_KEYS = ("alpha", "beta", "gamma", "min", "max")


def parse_size_term(text: str) -> SizeTerm:
    """``"F:alpha=0.3,beta=-0.5,min=0.3,max=2"`` -> SizeTerm (defaults: the paper's)."""
    name, _, params = str(text).partition(":")
    name = name.strip()
    if not name:
        raise InputError(f"terms {text!r}: no array name", hint='use "ARRAY:alpha=1,beta=1,gamma=0,min=0,max=inf"',
                         param="terms")
    term = SizeTerm(name)
    for part in params.split(","):
        part = part.strip()
        if not part:
            continue
        key, eq, value = part.partition("=")
        key = key.strip().lower()
        if not eq or key not in SIZE_TERM_KEYS:
            raise InputError(f"terms {text!r}: {part!r} is not one of {', '.join(k + '=V' for k in SIZE_TERM_KEYS)}",
                             param="terms")
        try:
            setattr(term, key, float(value))
        except ValueError:
            raise InputError(f"terms {text!r}: {key}={value!r} is not a number", param="terms") from None
    check_size_parameters(term)
    return term


def check_size_parameters(term: SizeTerm) -> None:
    for k in SIZE_TERM_KEYS:
        v = getattr(term, k)
        if np.isnan(v) or (k != "max" and not np.isfinite(v)):
            raise InputError(f"{term.array}: {k}={v} is not a finite number")
    if term.max <= 0:
        raise InputError(f"{term.array}: max={term.max:g} must be positive (mesh sizes are positive lengths)")
    if term.min < 0:
        raise InputError(f"{term.array}: min={term.min:g} must be >= 0")
    if term.min > term.max:
        raise InputError(f"{term.array}: min={term.min:g} is larger than max={term.max:g}")


def size_from_array(f: np.ndarray, term: SizeTerm) -> np.ndarray:
    """Eq. (12) on the values ``f``; raises InputError on values it cannot raise to β."""
    check_size_parameters(term)
    f = np.asarray(f, np.float64)
    beta = term.beta
    if beta != 1.0:
        if not float(beta).is_integer() and (f < 0).any():
            i = int(np.flatnonzero(f < 0)[0])
            raise InputError(f"array {term.array!r} has negative values (e.g. {f[i]:g} at point {i}) "
                             f"and beta={beta:g} is fractional", hint="use its absolute value (e.g. 'cardiomesh curvature --absolute')")
        if beta < 0 and (f == 0).any():
            i = int(np.flatnonzero(f == 0)[0])
            if not np.isfinite(term.max) or term.alpha <= 0:
                raise InputError(f"array {term.array!r} is 0 at point {i} and beta={beta:g} is negative: infinite size",
                                 hint="set max=M to bound it")
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        raw = term.alpha * np.power(f, beta) + term.gamma if beta != 1.0 else term.alpha * f + term.gamma
    raw = np.where(np.isnan(raw), -np.inf, raw)
    h = np.maximum(term.min, np.minimum(raw, term.max))
    bad = ~np.isfinite(h) | (h <= 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{term.describe()} gives a non-positive or infinite size at {int(bad.sum())} points "
                         f"(e.g. {h[i]:g} at point {i}, where {term.array}={f[i]:g})",
                         hint="raise min=, or change alpha/beta/gamma")
    return h


def combine_sizes(fields: Sequence[np.ndarray], terms: Sequence[SizeTerm]) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (13): the pointwise minimum of the terms' sizes; also which term won."""
    if not terms:
        raise InputError("no terms given", param="terms")
    hs = np.vstack([size_from_array(f, t) for f, t in zip(fields, terms)])
    which = np.argmin(hs, axis=0)
    return hs[which, np.arange(hs.shape[1])], which


def _apply(surface, name: str, values, tags, smooth_name, smooth_iterations, smooth_relaxation):
    """Write ``values`` (already restricted to ``mask`` when tags are given) into the surface."""
    from ..kernels.point_fields import smooth_point_field

    out = surface.copy()
    h, mask = values
    if mask is not None:
        old = np.asarray(out.point_data[name], np.float64).reshape(out.n_points, -1)[:, 0]
        h = np.where(mask, h, old)
    if not np.all(np.isfinite(h)) or (h <= 0).any():
        bad = np.flatnonzero(~np.isfinite(h) | (h <= 0))
        raise InputError(f"mesh size {name!r} would be non-positive or non-finite at {bad.size} points "
                         f"(e.g. point {int(bad[0])})",
                         hint="the existing values outside `tags` are invalid" if mask is not None else None,
                         param="tags")
    out.point_data[name] = h
    if smooth_name:
        out.point_data[smooth_name] = smooth_point_field(out.n_points, out.triangles, h,
                                                         smooth_iterations, smooth_relaxation)
    return out


def _selection(surface, name: str, tags: list[int] | None):
    """The point mask the run acts on (None: everywhere)."""
    from ..kernels.point_fields import tag_points
    from ..validate import require_point_array, require_tags_exist

    if not tags:
        return None
    if not surface.has_tags:
        raise InputError("tags given but the surface has no tags", param="tags")
    require_tags_exist(surface, tags, None)
    if name not in surface.point_data:
        raise InputError(f"tags needs an existing point array {name!r} to keep outside the tags",
                         hint="run once without `tags` first (e.g. size constant) to initialise it", param="tags")
    old = require_point_array(surface, name, None)
    if (old <= 0).any():
        raise InputError(f"the existing array {name!r} has non-positive values")
    return tag_points(surface.n_points, surface.triangles, surface.tags, tags)


def _field(surface, array: str, mask):
    from ..validate import require_point_array

    f = require_point_array(surface, array, None)
    return f if mask is None else np.where(mask, f, f[mask].mean() if mask.any() else 1.0)


def size_constant(surface, value: float, name: str = "h", tags: list[int] | None = None,
                  smooth_name: str | None = None, smooth_iterations: int = 10,
                  smooth_relaxation: float = 0.5):
    """h = γ on the selected points."""
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"value {value}: a mesh size must be a positive length", param="value")
    mask = _selection(surface, name, tags)
    h = np.full(surface.n_points, float(value))
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation)


def size_array(surface, array: str, alpha: float = 1.0, beta: float = 1.0, gamma: float = 0.0,
               min: float = 0.0, max: float = float("inf"), name: str = "h", tags: list[int] | None = None,
               smooth_name: str | None = None, smooth_iterations: int = 10,
               smooth_relaxation: float = 0.5):
    """Eq. (12) on one array."""
    term = SizeTerm(array, alpha, beta, gamma, min, max)
    mask = _selection(surface, name, tags)
    f = _field(surface, array, mask)
    h = size_from_array(f, term)
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation)


def size_combine(surface, terms, name: str = "h", tags: list[int] | None = None,
                 smooth_name: str | None = None, smooth_iterations: int = 10,
                 smooth_relaxation: float = 0.5):
    """Eq. (13): pointwise minimum of eq.-(12) terms; ``terms`` are SizeTerm or "F:alpha=…" strings."""
    terms = [parse_size_term(t) if isinstance(t, str) else t for t in terms]
    if not terms:
        raise InputError("terms: give at least one ARRAY:alpha=…,beta=…", param="terms")
    mask = _selection(surface, name, tags)
    fields = [_field(surface, t.array, mask) for t in terms]
    h, _which = combine_sizes(fields, terms)
    return _apply(surface, name, (h, mask), tags, smooth_name, smooth_iterations, smooth_relaxation)
