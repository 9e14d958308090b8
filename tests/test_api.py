"""The Python API: the README's notebook block runs as written and its result is the
mesh it says; the API names resolve lazily (importing the package imports no
algorithm), and every name is a function of the module it claims."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np

from conftest import ROOT


def _readme_block() -> str:
    text = (ROOT / "README.md").read_text()
    return re.search(r"<!-- api:start -->\s*```python\n(.*?)```\s*<!-- api:end -->", text, re.S).group(1)


def test_readme_python_block_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(_readme_block(), "README.md:python-api", "exec"), ns)
    from cardiomesh_cli.io import read_mesh
    from cardiomesh_cli.kernels import topology
    from cardiomesh_cli.validate import failures

    heart, tagged, tets = ns["heart"], ns["tagged"], ns["tets"]
    # the connection closed the two open surfaces: no boundary edge left, one band tag 3
    assert topology.edge_info(heart.triangles).counts.min() == 2
    assert set(np.unique(heart.tags).tolist()) == {1, 2, 3}
    # the tagger split the non-band triangles at the median height, the band untouched
    assert set(np.unique(tagged.tags).tolist()) == {1, 2, 3, 5}
    assert np.array_equal(tagged.tags[heart.tags == 3], heart.tags[heart.tags == 3])
    # the written tetrahedra: one volume tag, positive, conforming, the surface's triangles kept
    m = read_mesh(tmp_path / "lv_atrium.vtu")
    assert m.cell_type == "tetra" and set(np.unique(m.volume_tags).tolist()) == {10}
    assert failures(m, ["no_inverted", "conforming", "tagged"]) == []
    assert m.n_faces == tagged.n_cells and set(np.unique(m.face_tags).tolist()) == {1, 2, 3, 5}
    vol = topology.tet_volumes(m.points, m.cells).sum()
    assert abs(vol - abs(topology.signed_volume(tagged.points, tagged.triangles))) < 1e-6 * vol
    assert ns["engine"] == "conforming" and len(tets.cells) == m.n_cells


def test_api_names_resolve_to_their_modules():
    import importlib

    from cardiomesh_cli import api

    for name, (module, attr) in api._TABLE.items():
        assert getattr(api, name) is getattr(importlib.import_module(module), attr), name
        assert callable(getattr(api, name))
    import cardiomesh_cli

    assert cardiomesh_cli.tetmesh is api.tetmesh and cardiomesh_cli.api is api


def test_importing_the_package_imports_no_algorithm():
    code = ("import sys, cardiomesh_cli; import cardiomesh_cli.api; "
            "print(sorted(m for m in sys.modules if '.algorithms' in m or '.kernels' in m))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_api_errors_name_the_parameter_not_a_flag():
    """A function called from Python reports its own parameter names."""
    import pytest

    import cardiomesh_cli as cm
    from cardiomesh_cli.errors import InputError

    s = cm.sample("lv-wall", size=4.0)
    with pytest.raises(InputError) as exc:
        cm.tetmesh(s, size=-1.0)
    assert "size" in exc.value.message and "--size" not in exc.value.message
