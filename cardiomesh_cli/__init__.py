"""cardiomesh: tagged, simulation-ready cardiac surface and volume meshes.

The core package: CLI assembly, plugin registry, mesh model, I/O, errors,
console output and the geometry kernels that several plugins share.  Importing
it is cheap; heavy libraries load inside the functions that need them.
"""

__version__ = "0.1.0"

from .errors import CardiomeshError, InputError, MeshError, OutputRefused  # noqa: E402
from .mesh import DEFAULT_TAGS_ARRAY, Surface, VolumeMesh  # noqa: E402
from .plugin import Plugin  # noqa: E402

__all__ = [
    "__version__", "CardiomeshError", "InputError", "MeshError", "OutputRefused",
    "DEFAULT_TAGS_ARRAY", "Surface", "VolumeMesh", "Plugin",
]
