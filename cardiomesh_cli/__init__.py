"""cardiomesh: tagged, simulation-ready cardiac surface and volume meshes.

The core package: mesh model, I/O, validation, errors, provenance, console, the
CLI assembly and plugin registry; ``algorithms/`` (one module per algorithm of
the paper) over ``kernels/`` (the shared numerical kernels); the Python API in
:mod:`cardiomesh_cli.api`.  Importing it is cheap; heavy libraries load inside the
functions that need them.
"""

__version__ = "0.1.0"

import os as _os
import sys as _sys

# NumPy asks the kernel for transparent huge pages on every large array; where the
# kernel then compacts memory on the first touch (THP defrag "madvise", the default on
# many distributions) that makes allocating a few GB 3–10× slower (measured here:
# 3.2 GB first touch 3.5–10 s with, 1.1 s without).  Off unless the user chose (an integer:
# numpy's import reads it with int() and dies on anything else, which made every command an
# internal error; such a value is replaced).
try:
    int(_os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0"))
except ValueError:
    _os.environ["NUMPY_MADVISE_HUGEPAGE"] = "0"
# OpenMP threads (libgomp: gmsh, libigl, fTetWild) sleep while they wait instead of
# spinning: on a 2-core machine spinning threads left by one step took the cores the
# next needs (the paper-scale biventricular pipeline: remesh 13.9 -> 7.5 s, tetmesh
# 7.1 -> 5.1 s, fibres 22.9 -> 15.3 s, end to end 53.5 -> 41 s).  libgomp reads it once,
# when it is loaded, so it is set here, before any library that brings it; the user's
# own setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .errors import CardiomeshError, InputError, MeshError, OutputRefused  # noqa: E402
from .mesh import DEFAULT_TAGS_ARRAY, Surface, VolumeMesh  # noqa: E402
from .plugin import Plugin  # noqa: E402



class _DeferNumpySubmodules:
    """Load ``numpy.f2py`` and ``numpy.testing`` on first use only.  SciPy's array-API
    layer does ``from numpy import *``, which imports both (60 ms, a third of the
    ``import scipy.sparse`` every geometry command pays) though nothing here uses
    them: this import hook gives them importlib's LazyLoader, so they are executed when
    first touched.  A hook (not an import of numpy here): ``cardiomesh --help`` and
    the other commands that compute nothing never load numpy at all."""

    NAMES = ("numpy.f2py", "numpy.testing")

    def find_spec(self, name, path=None, target=None):
        if name not in self.NAMES:
            return None
        import importlib.util

        try:
            for finder in _sys.meta_path:
                find = getattr(finder, "find_spec", None)
                if finder is self or find is None:
                    continue
                spec = find(name, path, target)
                if spec is not None:
                    break
            else:
                return None
            if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                spec.loader = importlib.util.LazyLoader(spec.loader)
            return spec
        except Exception:  # never let start-up tuning break an import
            return None


if not any(isinstance(f, _DeferNumpySubmodules) for f in _sys.meta_path):
    _sys.meta_path.insert(0, _DeferNumpySubmodules())

def __getattr__(name: str):
    """The Python API (:mod:`cardiomesh_cli.api`), imported on first use: ``import
    cardiomesh_cli as cm; cm.tetmesh(...)`` costs nothing until it is called."""
    if name.startswith("__"):
        raise AttributeError(name)
    import importlib

    api = importlib.import_module(__name__ + ".api")
    if name == "api":
        return api
    if name in api.__all__:
        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "__version__", "CardiomeshError", "InputError", "MeshError", "OutputRefused",
    "DEFAULT_TAGS_ARRAY", "Surface", "VolumeMesh", "Plugin", "api",
]
