"""Issue 15: hostile pipelines, bad inputs, refused values, kills and sidecars.

Each test names the numbered defect of the issue it guards."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def tube_vtp(tmp_path):
    from cardiomesh_cli.io import write_mesh
    from cardiomesh_cli.samples import generate

    p = tmp_path / "in" / "tube.vtp"
    p.parent.mkdir()
    write_mesh(generate("tube"), p)
    return p


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _one_error_line(err: str, name: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and name in lines[0], err
    assert "internal error" not in lines[0], err
    return lines[0]


# ---------------------------------------------------------------- 1-4 pipelines


@pytest.mark.parametrize("ext", ["/../../../ABS.vtp", "../x.vtp", ".vtp/../../y", "exe", "vtp x"])
def test_1_ext_is_a_plain_extension_from_the_format_list(cli, tmp_path, tube_vtp, ext):
    victim = tmp_path / "ABS.vtp"
    victim.write_text("precious")
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n"
                    f"    ext: {json.dumps(ext)}\n  - run: transform\n    in: \"@transform\"\n")
    before = _files(tmp_path)
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 2
    assert "ext" in _one_error_line(r.err, "p.yaml")
    assert victim.read_text() == "precious"
    assert _files(tmp_path) == before


def test_1_a_valid_ext_still_works(cli, tmp_path, tube_vtp):
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n    ext: vtk\n")
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 0, r.err
    assert (tmp_path / "out" / "transform.vtk").is_file()


@pytest.mark.parametrize("save", ["link/x.vtp", "flink.vtp"])
def test_2_a_symlink_in_the_output_folder_cannot_lead_a_write_outside(cli, tmp_path, tube_vtp, save):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.vtp").write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "link").symlink_to(outside, target_is_directory=True)
    (out / "flink.vtp").symlink_to(outside / "x.vtp")
    spec = tmp_path / "p.yaml"
    spec.write_text(f"steps:\n  - run: transform\n    in: {tube_vtp}\n    with: {{scale: 2}}\n    save: {save}\n")
    r = cli("run", spec, "-o", out)
    assert r.code == 2
    assert "outside the output folder" in _one_error_line(r.err, save.split("/")[0])
    assert sorted(p.name for p in outside.iterdir()) == ["x.vtp"]
    assert (outside / "x.vtp").read_text() == "precious"


def _bomb(levels: int, where: str) -> str:
    lines = ["vars:", "  a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels + 1):
        lines.append(f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    if where == "vars":
        return "\n".join(lines + ["steps:", "  - run: transform", "    in: t.vtp"]) + "\n"
    return "\n".join(lines + ["steps:", "  - run: transform", f"    in: *a{levels}"]) + "\n"


@pytest.mark.parametrize("where", ["vars", "in"])
@pytest.mark.parametrize("dry", [True, False])
def test_3_yaml_alias_bomb_is_refused_fast(cli, tmp_path, where, dry):
    spec = tmp_path / "bomb.yaml"
    spec.write_text(_bomb(8, where))
    t0 = time.perf_counter()
    r = cli("run", spec, "-o", tmp_path / "out", *(["--dry-run"] if dry else []))
    assert time.perf_counter() - t0 < 5
    assert r.code == 2
    assert "aliases expand" in _one_error_line(r.err, "bomb.yaml")


def test_3_variable_substitution_bomb_is_refused(cli, tmp_path):
    lines = ["vars:", "  v0: " + "x" * 100]
    for i in range(1, 8):
        lines.append(f"  v{i}: \"" + "${v%d}" % (i - 1) * 10 + "\"")
    spec = tmp_path / "sub.yaml"
    spec.write_text("\n".join(lines + ["steps:", "  - run: transform", "    in: ${v7}"]) + "\n")
    r = cli("run", spec, "--dry-run")
    assert r.code == 2
    assert "substitution" in _one_error_line(r.err, "sub.yaml")


@pytest.mark.parametrize("blob", [bytes(range(256)) * 8, b"\x93\xff\xfe" * 100, b"steps: [\x00\x00]", b"42\n", b"- a\n- b\n"])
def test_4_random_bytes_are_not_a_yaml_pipeline(cli, tmp_path, blob):
    spec = tmp_path / "r.yaml"
    spec.write_bytes(blob)
    r = cli("run", spec, "-o", tmp_path / "out")
    assert r.code == 2
    line = _one_error_line(r.err, "r.yaml")
    assert "not a YAML pipeline" in line or "not valid YAML" in line
    assert not (tmp_path / "out").exists()
