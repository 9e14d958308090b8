"""Typer ≥ 0.25 vendors click as ``typer._click``; older ones use click itself.
Exceptions are looked up in whichever is installed (both, when both are)."""

from __future__ import annotations


def click_modules() -> list:
    mods = []
    try:
        from typer import _click as vendored  # type: ignore[attr-defined]

        mods.append(vendored)
    except ImportError:
        pass
    try:
        import click

        mods.append(click)
    except ImportError:
        pass
    return mods


def exception_classes(name: str) -> tuple[type, ...]:
    """Every class called ``name`` (Exit, ClickException, Abort, UsageError, ...)."""
    import typer

    found: list[type] = []
    candidates = [getattr(typer, name, None)]
    for m in click_modules():
        candidates += [getattr(m, name, None), getattr(getattr(m, "exceptions", None), name, None)]
    for c in candidates:
        if isinstance(c, type) and c not in found:
            found.append(c)
    return tuple(found)
