"""The README's "From a segmentation" walkthrough runs as written, in an empty folder,
from the seg-lv-defects sample (coincident vertices, a flipped cap, islands, a fold,
zero-area triangles) to a tetrahedral mesh."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import ROOT


def test_readme_segmentation_walkthrough_runs(tmp_path):
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import DEFAULT_CHECK, failures

    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- segmentation:start -->\s*```bash\n(.*?)```\s*<!-- segmentation:end -->", text, re.S).group(1)
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    for said in ("coincident vertices", "inconsistent orientation", "self-intersecting",  # check
                 "merged 206 coincident vertices", "island(s)", "re-oriented", "filling the hole",  # repair
                 "segmentation-like"):  # remesh
        assert said in r.stderr, said
    remeshed = read_mesh(tmp_path / "remeshed.vtp")
    assert failures(remeshed, list(DEFAULT_CHECK) + ["closed"]) == []
    vol = read_mesh(tmp_path / "cavity.vtu")
    assert set(np.unique(vol.face_tags)) == {1, 10, 11}
