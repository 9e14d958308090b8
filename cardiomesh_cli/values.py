"""Checked option values shared by every command: finite numbers, positive lengths,
points, int32 integers, thread counts.

Commands do not check these one by one (issue 15 found `--hausdorff nan`,
`--value inf`, `--scale 0`, `--tag 2147483648`, `--threads 100000` accepted by the
commands that forgot): :func:`harden` walks the click command tree once, when the
CLI (or a pipeline step) is built, and adds the check to every option by its type:

* every ``float`` option (also in tuples and lists) must be a finite number;
* a ``float`` option whose metavar is ``LENGTH`` (a length in file units) must
  also be positive, one whose metavar is ``FACTOR`` (a scale factor) non-zero;
* every ``int`` option must fit a 32-bit signed integer (what tags are stored as);
* an ``int`` option named ``threads`` above the core count is capped at it.

A refused value is a click usage error (exit 2, one ``error:`` line naming the option).
Parsers of text values (points ``X,Y,Z``, tag lists) call :func:`finite_point` and
:func:`check_int32` so the rules are the same.
"""

from __future__ import annotations

import math
import os

from .errors import InputError

INT32_MIN, INT32_MAX = -(2 ** 31), 2 ** 31 - 1
#: metavars that declare a positive (LENGTH) or non-zero (FACTOR) number
CHECKED_METAVARS = ("LENGTH", "FACTOR")


def core_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def is_finite_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_finite(value: float, what: str) -> float:
    if not is_finite_number(value):
        raise InputError(f"{what} {value!r} is not a finite number")
    return float(value)


def check_positive(value: float, what: str) -> float:
    check_finite(value, what)
    if not value > 0:
        raise InputError(f"{what} {value!r} must be positive")
    return float(value)


def check_nonzero(value: float, what: str) -> float:
    check_finite(value, what)
    if value == 0:
        raise InputError(f"{what} {value!r} must be non-zero")
    return float(value)


def check_int32(value: int, what: str) -> int:
    if not (INT32_MIN <= int(value) <= INT32_MAX):
        raise InputError(f"{what} {value} does not fit a 32-bit integer ({INT32_MIN}..{INT32_MAX})")
    return int(value)


def finite_point(values, what: str = "point") -> tuple[float, float, float]:
    """Three finite coordinates, or an InputError naming ``what``."""
    vals = list(values)
    if len(vals) != 3 or not all(is_finite_number(v) for v in vals):
        raise InputError(f"{what}: {','.join(map(str, vals))!r} is not X,Y,Z with finite numbers")
    return tuple(float(v) for v in vals)  # type: ignore[return-value]


def cap_threads(value: int) -> int:
    """0 means all cores; more than the cores is capped (libgomp aborts on 100000)."""
    n = core_count()
    return n if value == 0 else min(int(value), n)


# ---------------------------------------------------------------- the click hook


def _flat(value):
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from _flat(v)
    else:
        yield value


def _checker(param, kind: str, metavar: str):
    from .clickcompat import exception_classes

    bad_parameter = exception_classes("BadParameter")[0]
    name = next((o for o in param.opts if o.startswith("--")), param.opts[0] if param.opts else param.name)
    previous = param.callback

    def check(ctx, prm, value):
        source = ctx.get_parameter_source(prm.name) if hasattr(ctx, "get_parameter_source") else None
        if value is not None and getattr(source, "name", "") != "DEFAULT":  # a default is the command's choice
            try:
                for v in _flat(value):
                    if v is None:
                        continue
                    if kind == "float":
                        {"LENGTH": check_positive, "FACTOR": check_nonzero}.get(metavar, check_finite)(v, "value")
                    else:
                        check_int32(v, "value")
            except InputError as exc:
                raise bad_parameter(exc.message, ctx=ctx, param=prm) from None
            if kind == "int" and prm.name == "threads" and isinstance(value, int):
                value = cap_threads(value)
        return previous(ctx, prm, value) if previous is not None else value

    return check


def _kind(param) -> str | None:
    try:
        bare = param.bare_type() if callable(getattr(param, "bare_type", None)) else None
    except Exception:
        bare = None
    if bare is None:  # a plain click parameter
        bare = getattr(getattr(param, "type", None), "name", "")
    bare = str(bare).lower()
    if "float" in bare:
        return "float"
    if bare in ("int", "integer") or bare.startswith(("list[int", "tuple[int")):
        return "int"
    return None


def harden(cmd):
    """Add the value checks to every option of ``cmd`` (a click command or group, walked
    recursively); returns ``cmd``.  Idempotent."""
    subs = getattr(cmd, "commands", None)
    if isinstance(subs, dict):
        for sub in subs.values():
            harden(sub)
    for param in getattr(cmd, "params", []):
        if getattr(param, "_cardiomesh_checked", False) or getattr(param, "param_type_name", "") != "option":
            continue
        kind = _kind(param)
        if kind is None or getattr(param, "is_flag", False):
            continue
        param.callback = _checker(param, kind, (param.metavar or "").upper())
        param._cardiomesh_checked = True
    return cmd


def parse_point(text: str, what: str = "point") -> tuple[float, float, float]:
    try:
        vals = [float(v) for v in text.replace(";", ",").split(",")]
    except ValueError:
        vals = []
    if len(vals) != 3:
        raise InputError(f"{what}: {text!r} is not X,Y,Z")
    return finite_point(vals, what)
