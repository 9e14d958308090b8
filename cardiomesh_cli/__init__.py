"""cardiomesh: tagged, simulation-ready cardiac surface and volume meshes.

The core package: mesh model, I/O, validation, errors, provenance, console, the
CLI assembly and plugin registry; ``algorithms/`` (one module per algorithm of
the paper) over ``kernels/`` (the shared numerical kernels); the Python API in
:mod:`cardiomesh_cli.api`.  Importing it is cheap; heavy libraries load inside the
functions that need them.
"""

__version__ = "0.1.0"

import os as _os

# NumPy asks the kernel for transparent huge pages on every large array; where the
# kernel then compacts memory on the first touch (THP defrag "madvise", the default on
# many distributions) that makes allocating a few GB 3–10× slower (measured here:
# 3.2 GB first touch 3.5–10 s with, 1.1 s without).  Off unless the user chose.
_os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

from .errors import CardiomeshError, InputError, MeshError, OutputRefused  # noqa: E402
from .mesh import DEFAULT_TAGS_ARRAY, Surface, VolumeMesh  # noqa: E402
from .plugin import Plugin  # noqa: E402



def _defer_numpy_submodules() -> None:
    """Load ``numpy.f2py`` and ``numpy.testing`` on first use only.  SciPy's array-API
    layer does ``from numpy import *``, which imports both (60 ms, a third of the
    ``import scipy.sparse`` every geometry command pays) though nothing here uses
    them; with importlib's LazyLoader they are executed when first touched."""
    import importlib.util
    import sys

    import numpy

    for name in ("numpy.f2py", "numpy.testing"):
        if name in sys.modules:
            continue
        try:
            spec = importlib.util.find_spec(name)
            if spec is None or spec.loader is None:
                continue
            spec.loader = importlib.util.LazyLoader(spec.loader)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
            setattr(numpy, name.rsplit(".", 1)[1], module)  # else numpy.__getattr__ recurses
        except Exception:  # never let start-up tuning break an import
            sys.modules.pop(name, None)


_defer_numpy_submodules()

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
