"""cardiomesh: tagged, simulation-ready cardiac surface and volume meshes.

The core package: CLI assembly, plugin registry, mesh model, I/O, errors,
console output and the geometry kernels that several plugins share.  Importing
it is cheap; heavy libraries load inside the functions that need them.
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

__all__ = [
    "__version__", "CardiomeshError", "InputError", "MeshError", "OutputRefused",
    "DEFAULT_TAGS_ARRAY", "Surface", "VolumeMesh", "Plugin",
]
