"""Provenance: every output (command or pipeline step) records the version, the
command or step with its options and the sha256 of each input, in the file's own
metadata and in the sidecar OUT.json; identical input and options give
byte-identical files."""

from __future__ import annotations

import hashlib
import json

import pytest

from conftest import DATA

WALL = DATA / "lv_ellipsoid_wall.vtp"
TETS = DATA / "lv_ellipsoid_wall.mesh"


def sha(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def file_provenance(path):
    from cardiomesh_cli.io import read_header_provenance, read_mesh

    if path.suffix in (".msh", ".mesh"):
        text = read_header_provenance(path)
        assert text == read_mesh(path).field_data["cardiomesh_provenance"]
    else:
        text = read_mesh(path).field_data.get("cardiomesh_provenance")
    assert text, f"{path.name} carries no provenance"
    return json.loads(text)


@pytest.mark.parametrize("src, ext", [(WALL, ".vtp"), (WALL, ".msh"), (TETS, ".vtu"), (TETS, ".msh"), (TETS, ".mesh"),
                                      (WALL, ".vtk")])
def test_command_output_records_version_command_and_input_hash(cli, tmp_path, src, ext):
    from cardiomesh_cli import __version__

    out = tmp_path / f"out{ext}"
    assert cli("convert", src, out).code == 0
    side = json.loads((tmp_path / f"out{ext}.json").read_text())
    rec = side["provenance"]
    assert side["files"] == [out.name]
    assert rec["version"] == __version__ and rec["tool"] == "cardiomesh"
    assert rec["command"] == ["cardiomesh", "convert", src.name, "OUTPUT"]  # no folders, no output name (issue 15 item 16)
    assert rec["inputs"] == [{"path": src.name, "sha256": sha(src)}]
    assert file_provenance(out) == rec


def test_identical_command_gives_byte_identical_files(cli, tmp_path):
    for ext, src in ((".vtp", WALL), (".vtu", TETS), (".msh", TETS), (".mesh", TETS)):
        out = tmp_path / f"x{ext}"
        assert cli("convert", src, out).code == 0
        first, first_side = out.read_bytes(), (tmp_path / f"x{ext}.json").read_bytes()
        out.unlink()
        assert cli("convert", src, out).code == 0
        assert out.read_bytes() == first, ext
        assert (tmp_path / f"x{ext}.json").read_bytes() == first_side


PIPE = f"""
name: prov
vars:
  src: {TETS}
  scale: 1.5
steps:
  - id: scaled
    run: convert
    in: ${{src}}
    with: {{scale: "${{scale}}"}}
    save: scaled.vtu
  - id: gmsh
    run: convert
    in: "@scaled"
    with: {{msh-version: "4.1"}}
    save: scaled.msh
  - id: medit
    run: convert
    in: "@scaled"
    save: scaled.mesh
  - id: surface
    run: repair
    in: {WALL}
    save: wall.vtp
"""


def test_pipeline_outputs_record_the_step_its_options_and_the_chain(cli, tmp_path):
    spec = tmp_path / "p.yaml"
    spec.write_text(PIPE)
    out = tmp_path / "o"
    assert cli("run", spec, "-o", out).code == 0
    for name in ("scaled.vtu", "scaled.msh", "scaled.mesh", "wall.vtp"):
        rec = file_provenance(out / name)
        assert rec == json.loads((out / f"{name}.json").read_text())["provenance"], name
        step = rec["step"]
        assert step["pipeline"] == "prov"
        assert "command" not in rec  # the step replaces the command line
        if name == "wall.vtp":
            assert step["id"] == "surface" and step["command"] == "repair" and step["upstream"] == []
            assert step["pipeline_inputs"] == [{"path": WALL.name, "sha256": sha(WALL)}]
            assert rec["inputs"] == [{"path": WALL.name, "sha256": sha(WALL)}]
        else:
            assert step["pipeline_inputs"] == [{"path": TETS.name, "sha256": sha(TETS)}]
    rec = file_provenance(out / "scaled.msh")["step"]
    assert rec["id"] == "gmsh" and rec["inputs"] == ["@scaled"] and rec["options"] == {"msh-version": "4.1"}
    assert rec["upstream"] == [{"id": "scaled", "command": "convert", "inputs": [TETS.name], "options": {"scale": 1.5}}]


def test_identical_pipeline_runs_give_byte_identical_outputs_in_any_folder(cli, tmp_path):
    spec = tmp_path / "p.yaml"
    spec.write_text(PIPE)
    a, b = tmp_path / "a", tmp_path / "elsewhere" / "b"
    assert cli("run", spec, "-o", a).code == 0
    assert cli("run", spec, "-o", b).code == 0
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir()) and len(names) == 8
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n
    # a different option changes the recorded step (and the geometry), nothing else
    c = tmp_path / "c"
    assert cli("run", spec, "-o", c, "--set", "scale=2").code == 0
    assert (c / "wall.vtp").read_bytes() == (a / "wall.vtp").read_bytes()
    assert (c / "scaled.vtu").read_bytes() != (a / "scaled.vtu").read_bytes()
    assert file_provenance(c / "scaled.vtu")["step"]["options"] == {"scale": 2}


def test_tetmesh_in_a_pipeline_is_deterministic(cli, tmp_path):
    """A real meshing step: same input and options, same bytes (VTU and MSH)."""
    spec = tmp_path / "t.yaml"
    spec.write_text(f"""
steps:
  - id: tets
    run: tetmesh
    in: {WALL}
    with: {{size: 3.0}}
    save: tets.vtu
  - id: msh
    run: convert
    in: "@tets"
    save: tets.msh
""")
    assert cli("run", spec, "-o", tmp_path / "a").code == 0
    assert cli("run", spec, "-o", tmp_path / "b").code == 0
    for n in ("tets.vtu", "tets.msh", "tets.vtu.json", "tets.msh.json"):
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes(), n
    from cardiomesh_cli.io import read_mesh

    m = read_mesh(tmp_path / "a" / "tets.vtu")
    assert m.n_cells > 500 and set(map(int, m.face_tags)) == {5, 6, 7}
