"""The algorithms of Fedele & Quarteroni, one module each, named as in the paper:

surface_connection (2.1.1), boolean_connection (2.1.2), harmonic_connection (2.1.3),
surface_thickening (2.1.4), surface_tagger (2.2), harmonic_extension (2.3.1),
surface_thickness (2.3.2), surface_mesh_size (2.3.3), mesh_connection (2.4.1),
mesh_refinement (2.4.2), tet_hex (2.4.3); and the tools around them: remeshing,
tetrahedral_meshing, repair, capping, transform, curvature.

Each takes meshes (:class:`cardiomesh_cli.mesh.Surface` / ``VolumeMesh``) and plain
parameters and returns meshes and a result record; the public ones are listed in
:mod:`cardiomesh_cli.api`.  Heavy libraries are imported inside the functions."""
