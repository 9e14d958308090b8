"""Shared numerical kernels the algorithms are built from: topology (edges, faces,
components), cells (tetrahedron and hexahedron tables and face keys), the
Laplace–Beltrami operator, distances, self-intersection tests, level-set cuts,
geodesics, rings, registration, quality measures, point fields, polyline files and
the process pool (``parallel``).  A kernel checks its own arguments and names them
by their parameter names; it imports no algorithm and no plugin."""
