"""The plugin contract.

A plugin is a small object named by an entry point in the group
``cardiomesh.plugins``.  The entry point's name is the command path with dots
(``connect.surfaces`` becomes ``cardiomesh connect surfaces``); the object is a
:class:`Plugin` carrying a one-line summary, the Typer command function and the
plain Python function that does the work on in-memory meshes (so pipelines and
tests call it without files).

Importing a plugin module must stay cheap: no open3d, igl, mmgpy, pytetwild,
pyvista or vtk at module level.  Import them inside the function that needs them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

ENTRY_POINT_GROUP = "cardiomesh.plugins"


@dataclass
class Plugin:
    path: str
    summary: str
    command: Callable[..., Any]
    function: Callable[..., Any] | None = None
    #: names of the pipeline-step parameters that are input meshes / output meshes
    inputs: tuple[str, ...] = ("input",)
    outputs: tuple[str, ...] = ("output",)
    #: extra metadata a plugin wants to publish (shown by ``cardiomesh plugins --json``)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def parts(self) -> list[str]:
        return self.path.replace(" ", ".").split(".")


#: Help texts of the command groups the built-in plugins use.  A third-party
#: plugin that adds a new group gets a generic help text.
GROUP_HELP = {
    "connect": "Join surfaces or volume meshes (surface-, boolean-, harmonic- and mesh-connection).",
    "tag": "Create tags on a surface (surface-tagger: simple-array, clip-array, harmonic-array, connectivity, draw, constant).",
    "size": "Build mesh-size fields on a surface (surface-mesh-size: constant, array, combine).",
}
