"""The README's tour runs as written, in an empty folder, on samples that cardiomesh
makes itself (docs never drift)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import ROOT


def test_readme_tour_runs(tmp_path):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- tour:start -->\s*```bash\n(.*?)```\s*<!-- tour:end -->", text, re.S).group(1)
    assert "../" not in block and "$D" not in block  # the tour reads nothing beside the repository
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.validate import failures

    wall = read_mesh(tmp_path / "wall.vtp")
    assert set(map(int, set(wall.tags))) == {1, 2, 3}
    assert failures(wall, ["closed", "manifold", "outward", "no_self_intersections"]) == []
    hexes = read_mesh(tmp_path / "lv_hex.vtu")
    assert hexes.cell_type == "hexahedron" and hexes.n_cells == 4 * 8 * read_mesh(tmp_path / "lv_tets.vtu").n_cells
    assert (tmp_path / "report.html").stat().st_size > 10_000
