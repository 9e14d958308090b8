"""Errors with exit codes.

Every failure a user can cause (a bad file, a bad option, a mesh that does not meet
an algorithm's precondition) is an :class:`InputError` and ends the command with
exit code 2 and one line on stderr.  Anything else is an internal error (exit 1).
"""

from __future__ import annotations

from pathlib import Path


class CardiomeshError(Exception):
    """Base class: an error with an exit code and a one-line message."""

    exit_code = 1

    def __init__(self, message: str, path: str | Path | None = None, hint: str | None = None):
        self.message = message
        self.path = str(path) if path is not None else None
        self.hint = hint
        super().__init__(self.one_line())

    def one_line(self) -> str:
        text = f"{self.path}: {self.message}" if self.path else self.message
        if self.hint:
            text += f" ({self.hint})"
        return " ".join(text.split())


class InputError(CardiomeshError):
    """Bad usage or bad input: exit code 2."""

    exit_code = 2


class MeshError(InputError):
    """A mesh that fails a requirement (not closed, non-manifold, ...): exit code 2."""


class OutputRefused(InputError):
    """The result failed its own validation and was not written: exit code 2."""


class InternalError(CardiomeshError):
    exit_code = 1
