"""The README's "From a segmentation" walkthrough runs as written, on a generated
segmentation-like cavity with a fin and a flipped cap (tests/seglike.py)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

import seglike
from conftest import ROOT


def test_readme_segmentation_walkthrough_runs(tmp_path):
    from cardiomesh_cli.io import read_mesh, write_mesh
    from cardiomesh_cli.validate import DEFAULT_CHECK, failures

    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- segmentation:start -->\s*```bash\n(.*?)```\s*<!-- segmentation:end -->", text, re.S).group(1)
    s = seglike.with_fin()
    cap = s.tags == seglike.CAP
    s.triangles[cap] = s.triangles[cap][:, [0, 2, 1]]
    write_mesh(s, tmp_path / "cavity.vtp")
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "non-manifold" in r.stderr and "removed 1 fin(s)" in r.stderr
    assert "re-oriented 162 triangles" in r.stderr and "segmentation-like" in r.stderr
    remeshed = read_mesh(tmp_path / "remeshed.vtp")
    assert failures(remeshed, list(DEFAULT_CHECK) + ["closed"]) == []
    vol = read_mesh(tmp_path / "cavity.vtu")
    assert set(np.unique(vol.face_tags)) == {seglike.WALL, seglike.CAP}
