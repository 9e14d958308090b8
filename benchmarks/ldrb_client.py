"""fenicsx-ldrb on a Gmsh mesh, run by the DOLFINx interpreter (a separate Python):

    PYTHON benchmarks/ldrb_client.py MESH.msh OUT.npz MARKERS_JSON ANGLES_JSON

Writes the P1 dof coordinates and f0, s0, n0 to OUT.npz and prints
``RESULT {"call_s": ...}`` (the time inside ``dolfinx_ldrb``).  Used by
``tests/test_fibers.py`` (the comparison) and ``benchmarks/bench_fibers.py``.
``import dolfinx_solver`` first (it puts the bundled MPI on the loader path);
fenicsx-ldrb imports adios2/adios4dolfinx for its save functions only, which fail to
import without MPI builds, so they are stubbed when missing.
"""
import json
import sys
import time
import types

import dolfinx_solver  # noqa: F401

for name in ("adios2", "adios4dolfinx"):
    try:
        __import__(name)
    except Exception:
        sys.modules[name] = types.ModuleType(name)

import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402
from dolfinx import io  # noqa: E402
import ldrb  # noqa: E402

path, out, markers, angles = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), json.loads(sys.argv[4])
data = io.gmsh.read_from_msh(path, MPI.COMM_WORLD, 0, gdim=3)
t0 = time.perf_counter()
res = ldrb.dolfinx_ldrb(mesh=data.mesh, ffun=data.facet_tags, markers=markers, **angles)
call = time.perf_counter() - t0
V = res.f0.function_space
np.savez(out, x=V.tabulate_dof_coordinates(), f0=res.f0.x.array.reshape(-1, 3),
         s0=res.s0.x.array.reshape(-1, 3), n0=res.n0.x.array.reshape(-1, 3))
print("RESULT " + json.dumps({"call_s": call}))
