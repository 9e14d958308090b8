"""cardiomesh report: one self-contained HTML quality report for one or more meshes
(the builder is :mod:`cardiomesh_cli.report`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.options import TagsArray


def command(
    inputs: Annotated[list[Path], typer.Argument(help="Mesh files to report on (surfaces or volume meshes).", show_default=False)],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output HTML file (self-contained: pictures embedded as base64 PNG).")],
    size_array: Annotated[Optional[str], typer.Option("--size-array", help="Array drawn as the size field (default: the first of h, hhat, h_smooth, size, mesh_size present).")] = None,
    title: Annotated[str, typer.Option("--title", help="Title of the report.")] = "cardiomesh report",
    tags_array: TagsArray = None,
):
    """Write one self-contained HTML report: per mesh, pictures coloured by tag
    (and a clipped view for volume meshes) and by the size field, a table of tags
    with their areas and volumes, histograms of element quality and edge length,
    the validation checks, and the provenance recorded in the file or its sidecar.
    """
    from cardiomesh_cli.console import info
    from cardiomesh_cli.errors import InputError
    from cardiomesh_cli.options import load_mesh

    if output.suffix.lower() not in (".html", ".htm"):
        raise InputError("the report must be an .html file", output)
    for p in inputs:
        if p.resolve() == output.resolve():
            raise InputError("the report would overwrite an input", output)
    from cardiomesh_cli import provenance
    from cardiomesh_cli.options import write_with_sidecar
    from cardiomesh_cli.report import build_report

    meshes = [(load_mesh(p, tags_array), p) for p in inputs]
    write_with_sidecar(output, lambda: [build_report(meshes, output, title=title, size_array=size_array)],
                       provenance.record(list(inputs), output=output))
    info(f"wrote {output}")


plugin = Plugin(path="report", summary="Write a self-contained HTML report: pictures, tag areas/volumes, quality histograms, provenance.",
                command=command, function="cardiomesh_cli.report:build_report", requires={"inputs": ("mesh",)}, outputs=("output",))
