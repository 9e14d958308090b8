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

    def __init__(self, message: str, path: str | Path | None = None, hint: str | None = None, *,
                 param: str | tuple[str, ...] | None = None):
        self.message = message
        self.path = str(path) if path is not None else None
        self.hint = hint
        #: the parameter(s) of the function the message is about, named in it by their own
        #: names (an algorithm names its own parameters; the command layer shows the
        #: options instead, see ``as_command``)
        self.param = param
        super().__init__(self.one_line())

    def as_command(self, path: str | Path | None = None, flags: dict[str, str] | None = None,
                   files: dict[str, str | Path] | None = None) -> "CardiomeshError":
        """The same error as a command reports it: a message that starts with one of
        its parameters' names starts with the option instead (``flags[param]``, by
        default ``--`` and the name with dashes), a parameter named in backquotes
        elsewhere in it or in the hint becomes the option too, and the input file is
        named when the error names none.  ``files`` maps the parameters that are input
        meshes (``s1``, ``s2`` of a two-input algorithm) to their files: an error about
        one of them names its file, and such a parameter in backquotes becomes the file
        name.  The one place where parameter names become option and file names."""
        message, hint = self.message, self.hint
        files = {k: str(v) for k, v in (files or {}).items() if v is not None}
        params = (self.param,) if isinstance(self.param, str) else tuple(self.param or ())
        for name, file in files.items():
            message = message.replace(f"`{name}`", file)
            hint = hint.replace(f"`{name}`", file) if hint else hint
        about = next((files[p] for p in params if p in files), None)
        if self.path is None and about is not None:
            path = about
        for param in params:
            if param in files:
                continue
            flag = (flags or {}).get(param) or "--" + param.replace("_", "-")
            rest = message[len(param):]
            if message.startswith(param) and not (rest[:1].isalnum() or rest[:1] == "_"):
                message = flag + rest
            # elsewhere (and in the hint) a parameter is named in backquotes: "give both
            # `internal` and `external` tags" with ``param=("internal", "external")``
            message = message.replace(f"`{param}`", flag)
            hint = hint.replace(f"`{param}`", flag) if hint else hint
        if (message, hint) == (self.message, self.hint) and (self.path is not None or path is None):
            return self
        out = type(self)(message, self.path if self.path is not None else path, hint)
        out.__cause__ = self.__cause__
        return out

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
