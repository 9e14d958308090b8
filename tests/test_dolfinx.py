"""DOLFINx as a client: a cardiomesh LV tet mesh loaded from .msh and from .xdmf, its
cell and facet tags (and Gmsh names) checked, and a Laplace problem (0 on ENDO, 1 on
EPI) solved on it; with fenicsx-ldrb installed beside DOLFINx, LDRB fibres computed on it.

DOLFINx runs in a subprocess: ``dolfinx-solver-real`` ships cp312 wheels only (this
project's venv may be 3.11), h5py and dolfinx in one process clash (``ValueError: Not a
datatype``), and ``import dolfinx_solver`` must come before ``import dolfinx`` (else
``libmpi.so.12`` is not found).  The interpreter is ``$CARDIOMESH_DOLFINX_PYTHON``, else
``.venv-fenics/bin/python`` in the repository, else this one; the module is skipped
only when none of them imports dolfinx.  Set-up::

    python3.12 -m venv .venv-fenics && .venv-fenics/bin/pip install dolfinx-solver-real gmsh
    .venv-fenics/bin/pip install fenicsx-ldrb packaging   # optional: the LDRB test
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cardiomesh_cli.io import write_mesh
from cardiomesh_cli.io.tagnames import TAG_NAMES_KEY

ROOT = Path(__file__).resolve().parents[1]
NAMES = {5: "BASE", 6: "ENDO", 7: "EPI", 8: "MYOCARDIUM"}

CLIENT = r'''
import json, sys
import dolfinx_solver  # noqa: F401  (first: puts the bundled MPI on the loader path)
import numpy as np
from mpi4py import MPI
import dolfinx
import ufl
from dolfinx import fem, io
from dolfinx.fem.petsc import LinearProblem

path, kind, endo, epi = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
comm = MPI.COMM_WORLD
out = {"dolfinx": dolfinx.__version__}
if kind == "msh":
    data = io.gmsh.read_from_msh(path, comm, 0, gdim=3)
    msh, ct, ft = data.mesh, data.cell_tags, data.facet_tags
    out["physical_groups"] = {k: [int(x) for x in v] for k, v in (data.physical_groups or {}).items()}
else:
    with io.XDMFFile(comm, path, "r") as f:
        msh = f.read_mesh(name="mesh")
        ct = f.read_meshtags(msh, name="mesh")
    msh.topology.create_connectivity(msh.topology.dim - 1, msh.topology.dim)
    with io.XDMFFile(comm, path[:-5] + "_facets.xdmf", "r") as f:
        ft = f.read_meshtags(msh, name="mesh_facets")
tdim = msh.topology.dim
msh.topology.create_connectivity(tdim - 1, tdim)
out["cells"] = int(msh.topology.index_map(tdim).size_global)
out["points"] = int(msh.geometry.x.shape[0])
out["cell_tags"] = {str(int(v)): int((ct.values == v).sum()) for v in np.unique(ct.values)}
out["facet_tags"] = {str(int(v)): int((ft.values == v).sum()) for v in np.unique(ft.values)}
V = fem.functionspace(msh, ("Lagrange", 1))
bcs = [fem.dirichletbc(dolfinx.default_scalar_type(val), fem.locate_dofs_topological(V, tdim - 1, ft.find(tag)), V)
       for tag, val in ((endo, 0.0), (epi, 1.0))]
u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
a = ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx
L = fem.Constant(msh, dolfinx.default_scalar_type(0.0)) * v * ufl.dx
uh = LinearProblem(a, L, bcs=bcs, petsc_options={"ksp_type": "preonly", "pc_type": "lu"},
                   petsc_options_prefix="laplace_").solve()
x = uh.x.array
interior = np.ones(len(x), bool)
for b in bcs:
    interior[b.dof_indices()[0]] = False
out.update(min=float(x.min()), max=float(x.max()), std=float(x.std()), n_interior=int(interior.sum()),
           interior_min=float(x[interior].min()), interior_max=float(x[interior].max()))
print("RESULT " + json.dumps(out))
'''


def _dolfinx_python() -> str | None:
    candidates = [os.environ.get("CARDIOMESH_DOLFINX_PYTHON"), str(ROOT / ".venv-fenics" / "bin" / "python"),
                  sys.executable]
    for py in candidates:
        if not py or not Path(py).exists():
            continue
        try:
            r = subprocess.run([py, "-c", "import dolfinx_solver, dolfinx"], capture_output=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if r.returncode == 0:
            return py
    return None


PYTHON = _dolfinx_python()
pytestmark = pytest.mark.skipif(PYTHON is None, reason="dolfinx cannot be imported (pip install 'cardiomesh[fenics]' on Python >= 3.12, or set CARDIOMESH_DOLFINX_PYTHON)")


@pytest.fixture(scope="module")
def lv():
    from cardiomesh_cli.mesh import Surface
    from cardiomesh_cli.samples import generate
    from cardiomesh_cli.algorithms.tetrahedral_meshing import tetmesh

    s = generate("lv-wall", size=4)
    m, _, _ = tetmesh(Surface(s.points, s.triangles, s.tags), size=3.0)
    m.field_data[TAG_NAMES_KEY] = dict(NAMES)
    return m


LDRB_CLIENT = r'''
import json, sys, types
import dolfinx_solver  # noqa: F401
# fenicsx-ldrb imports adios2/adios4dolfinx at module level for its save functions only;
# without an MPI build of adios2 they fail to import, and nothing used here needs them
for name in ("adios2", "adios4dolfinx"):
    try:
        __import__(name)
    except Exception:
        sys.modules[name] = types.ModuleType(name)
import numpy as np
from mpi4py import MPI
from dolfinx import io
import ldrb

data = io.gmsh.read_from_msh(sys.argv[1], MPI.COMM_WORLD, 0, gdim=3)
res = ldrb.dolfinx_ldrb(mesh=data.mesh, ffun=data.facet_tags, markers={"base": 5, "lv": 6, "epi": 7})
out = {}
for name, i in (("fiber", 0), ("sheet", 1), ("sheet_normal", 2)):  # LDRBOutput(f0, s0, n0, ...)
    a = res[i].x.array.reshape(-1, 3)
    n = np.linalg.norm(a, axis=1)
    out[name] = {"n": len(a), "finite": bool(np.isfinite(a).all()), "min_norm": float(n.min()), "max_norm": float(n.max())}
f, s = res[0].x.array.reshape(-1, 3), res[1].x.array.reshape(-1, 3)
out["max_abs_dot_fiber_sheet"] = float(np.abs((f * s).sum(1)).max())
print("RESULT " + json.dumps(out))
'''


def _ldrb_importable() -> bool:
    code = ("import sys, types\nimport dolfinx_solver\nfor n in ('adios2', 'adios4dolfinx'):\n"
            "    try:\n        __import__(n)\n    except Exception:\n        sys.modules[n] = types.ModuleType(n)\n"
            "import ldrb")
    return PYTHON is not None and subprocess.run([PYTHON, "-c", code], capture_output=True, timeout=300).returncode == 0


def _run(path: Path, kind: str, client: str = CLIENT) -> dict:
    r = subprocess.run([PYTHON, "-c", client, str(path), kind, "6", "7"], capture_output=True, text=True,
                       timeout=900, cwd=path.parent)
    assert r.returncode == 0, r.stderr[-2000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


@pytest.mark.parametrize("ext, kind", [(".msh", "msh"), (".xdmf", "xdmf")])
def test_dolfinx_reads_tags_and_solves_laplace(tmp_path, lv, ext, kind):
    path = tmp_path / f"lv{ext}"
    write_mesh(lv, path)
    res = _run(path, kind)
    assert res["cells"] == lv.n_cells and res["points"] == lv.n_points
    assert res["cell_tags"] == {"8": lv.n_cells}
    u, c = np.unique(lv.face_tags, return_counts=True)
    assert res["facet_tags"] == {str(int(t)): int(n) for t, n in zip(u, c)}
    if kind == "msh":  # Gmsh names reach DOLFINx
        assert res["physical_groups"] == {n: [3 if t == 8 else 2, t] for t, n in NAMES.items()}
    # harmonic: the Dirichlet data bound the solution (maximum principle), interior strictly inside
    assert res["min"] >= -1e-6 and res["max"] <= 1 + 1e-6
    assert res["n_interior"] > 0 and 0 < res["interior_min"] and res["interior_max"] < 1
    assert res["std"] > 0.1


@pytest.mark.slow
def test_ldrb_fibres_on_cardiomesh_lv(tmp_path, lv):
    """fenicsx-ldrb (rule-based fibres) on the cardiomesh LV read from .msh: unit, finite,
    fibre orthogonal to sheet.  ~70 s, mostly FFCx/numba compilation."""
    if not _ldrb_importable():
        pytest.skip("fenicsx-ldrb cannot be imported by the DOLFINx interpreter")
    path = tmp_path / "lv.msh"
    write_mesh(lv, path)
    res = _run(path, "msh", LDRB_CLIENT)
    for name in ("fiber", "sheet", "sheet_normal"):
        r = res[name]
        assert r["n"] == lv.n_points and r["finite"], name
        assert abs(r["min_norm"] - 1) < 1e-6 and abs(r["max_norm"] - 1) < 1e-6, name
    assert res["max_abs_dot_fiber_sheet"] < 1e-6
