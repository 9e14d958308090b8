# Section 3.1 of Fedele & Quarteroni: a single-chamber muscle mesh from smooth
# segmentations of the epicardium and the endocardium.
#
#   boolean-connection epi − endo (tags 1 epicardium, 2 endocardium, 3 the valve
#   ring band) → thickness → thickening to a minimum wall thickness → thickness
#   again → mesh size from the thickness (and its smoothed copy hhat) → remesh
#   → conforming tetrahedral mesh → tet-hex (4 hexahedra per tetrahedron);
#   finally rule-based fibres on the tetrahedra (LDRB, Bayer et al. 2012; beyond
#   the paper: the valve ring band 3 is the base).
#
# The inputs are the sample pair lv-epi / lv-endo (the endocardium pokes out
# through the epicardium's base cap, as segmentations deliver them), with a
# thinner equator (3 mm) than apex (4 mm) so the thickening has work to do.
#
#   cardiomesh run lv-muscle -o out/lv --set min_thickness=3.8
name: lv-muscle
description: boolean-connection, thickness, thickening, size from thickness, remesh, tetmesh, tethex, fibres
vars:
  r_epi_short: 11      # sample epicardium's short radius (mm); the endocardium's is 8
  size: 1.5            # remeshing size of the boolean connection (mm)
  clip: 0.75           # epsilon: the parts are cut back this far from the intersection (mm)
  min_thickness: 3.5   # thickening target sigma (mm)
  alpha: 0.4           # mesh size h = alpha * thickness, clipped to [h_min, h_max]
  h_min: 0.8
  h_max: 2.0
  staircase: 0         # > 0: the sample surfaces as a segmentation of this voxel size gives them (mm): staircase, jagged tag borders and rings
steps:
  - id: epi_raw
    run: sample
    in: lv-epi
    with: {param: "r_epi_short=${r_epi_short}", staircase: "${staircase}"}
  - id: epi   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@epi_raw"
    with: {size: "${size}", surface-kind: segmentation}
  - id: endo_raw
    run: sample
    in: lv-endo
    with: {param: "r_epi_short=${r_epi_short}", staircase: "${staircase}"}
  - id: endo   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@endo_raw"
    with: {size: "${size}", surface-kind: segmentation}
  - id: wall
    run: connect boolean
    in: ["@epi", "@endo"]
    with: {op: difference, clip-distance: "${clip}", size: "${size}"}
    save: lv_wall.vtp
  - id: thick
    run: thickness
    in: "@wall"
    with: {internal: "2", external: "1"}
  - id: thicker
    run: thicken
    in: "@thick"
    with: {array: thickness, min: "${min_thickness}", alpha: 1, iterations: 6, internal: "2", external: "1"}
  - id: thick2
    run: thickness
    in: "@thicker"
    with: {internal: "2", external: "1"}
    save: lv_thickened.vtp
  - id: h
    run: size array
    in: "@thick2"
    with: {array: thickness, alpha: "${alpha}", min: "${h_min}", max: "${h_max}", name: h, smooth-name: hhat}
  - id: surface
    run: remesh
    in: "@h"
    with: {size-array: hhat}
    save: lv_surface.vtp
  - id: tets
    run: tetmesh
    in: "@surface"
    with: {size-array: hhat, volume-tag: 8, engine: conforming}
    save: lv_tets.vtu
  - id: hexes
    run: tethex
    in: "@tets"
    save: lv_hexes.vtu
  - id: fibres
    run: fibers
    in: "@tets"
    with: {base: "3", endo: "2", epi: "1", save-fields: true}
    save: lv_fibres.vtu
