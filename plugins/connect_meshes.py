"""cardiomesh connect meshes: join two tetrahedral meshes by a conforming connecting mesh (paper §2.4.1)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from cardiomesh_cli import Plugin
from cardiomesh_cli.plugin import VOLUME_GUARANTEES
from cardiomesh_cli.options import Force, Output, TagsArray


INPUT = ("volume", "finite", "no_inverted", "no_degenerate", "conforming")


def connect_volume_meshes(mesh1, mesh2, tags1, tags2, size, pair="auto", volume_tags=None, wall_tags=None, threads=1):
    """Ω = Ω1 ∪ Ω2 ∪ Ω3 with Ω3 meshed between the regions tags1 ⊂ ∂Ω1 and tags2 ⊂ ∂Ω2.
    Returns (VolumeMesh, report)."""
    from cardiomesh_cli.algorithms.mesh_connection import check_size, connect_meshes

    return connect_meshes(mesh1, mesh2, list(tags1), list(tags2), size, pair, volume_tags, wall_tags, threads)


def command(
    mesh1: Annotated[Path, typer.Argument(help="First tetrahedral mesh Ω1 (with tagged boundary triangles, e.g. from 'cardiomesh tetmesh').", show_default=False)],
    mesh2: Annotated[Path, typer.Argument(help="Second tetrahedral mesh Ω2.", show_default=False)],
    output: Output,
    tags1: Annotated[str, typer.Option("--tags1", help="Surface tags of the region T1 ⊂ ∂Ω1 to connect, comma-separated (e.g. the annulus).", show_default=False)],
    tags2: Annotated[str, typer.Option("--tags2", help="Surface tags of the region T2 ⊂ ∂Ω2 to connect; T2 must have as many boundary rings as T1.", show_default=False)],
    size: Annotated[float, typer.Option("--size", metavar="LENGTH", help="Edge length of the connecting mesh Ω3 and its walls (file units).", show_default=False)],
    pair: Annotated[str, typer.Option("--pair", help="Ring pairing: auto (minimum mean distance) or I:J,... with ring numbers or labels of mesh 1 and mesh 2 (R1:R2,R2:R1); 'cardiomesh info' lists the rings.")] = "auto",
    volume_tags: Annotated[Optional[str], typer.Option("--volume-tags", help="A,B,C: volume tags of Ω1, Ω2 and Ω3. Default: Ω1 and Ω2 keep theirs (Ω2's moved to a new tag if they coincide), Ω3 gets the next free tag.")] = None,
    wall_tags: Annotated[Optional[str], typer.Option("--wall-tags", help="Surface tags of the new walls, one per ring pair, comma-separated. Default: the next free surface tags.")] = None,
    threads: Annotated[int, typer.Option("--threads", min=0, help="Threads for the mesher (0 = all cores).")] = 1,
    tags_array: TagsArray = None,
    force: Force = False,
):
    """Connect two tetrahedral meshes at two topologically equivalent regions of
    their boundaries (mesh-connection, paper §2.4.1), e.g. an atrium and a
    ventricle at their valve annuli.

    The regions' boundary rings are paired (same count required), each pair is
    joined by a wall made by the surface connection and remeshed at --size while
    the regions stay exactly as they are; the closed surface T1 ∪ T2 ∪ walls is
    meshed conformingly and the three meshes are merged with the repeated points
    removed.  The result is conforming, has one volume tag per part, a tag per
    new wall and every original surface tag (T1 and T2 become tagged interfaces).
    """
    from cardiomesh_cli import console
    from cardiomesh_cli.options import load_volume, parse_int_list, reporting, save
    from cardiomesh_cli.algorithms.mesh_connection import check_size, connect_meshes

    with reporting():  # before reading the files
        check_size(size)
    t1 = parse_int_list(tags1, "--tags1")
    t2 = parse_int_list(tags2, "--tags2")
    vt = parse_int_list(volume_tags, "--volume-tags") or None
    wt = parse_int_list(wall_tags, "--wall-tags") or None
    m1 = load_volume(mesh1, tags_array)
    m2 = load_volume(mesh2, tags_array)
    with console.step(f"connecting {m1.n_cells} + {m2.n_cells} tetrahedra"), reporting(mesh1, files={"m1": mesh1, "m2": mesh2}):
        out, rep = connect_meshes(m1, m2, t1, t2, size, pair, vt, wt, threads)
    pairs = ", ".join(f"{a}↔{b}" for a, b in rep["pairs"])
    console.info(f"{rep['rings']} ring pairs ({pairs}); walls tagged {', '.join(map(str, rep['wall_tags']))}; "
                 f"volume tags {rep['volume_tags'][0]}, {rep['volume_tags'][1]}, {rep['volume_tags'][2]}; "
                 f"{rep['connection_tets']} connecting tetrahedra, {rep['tets']} in all")
    save(out, output, inputs=[mesh1, mesh2], force=force, tags_array=tags_array,
         extra={"connect_meshes": rep})


plugin = Plugin(path="connect.meshes", summary="Join two tetrahedral meshes by a conforming connecting mesh at matching regions.",
                command=command, function=connect_volume_meshes,
                requires={"mesh1": INPUT, "mesh2": INPUT}, guarantees={"output": VOLUME_GUARANTEES})
