# Section 3.2 of Fedele & Quarteroni: tagging and sizing a biventricular wall,
# then remeshing it with the size field and meshing the myocardium.
# Saved: biv_sized.vtp (tags and size fields on the input triangles),
# biv_surface.vtp (remeshed to hhat), biv_tets.vtu (the tetrahedral myocardium),
# biv_fibres.vtu (beyond the paper: LDRB fibres on it, the annuli 11, 12 as the base).
#
# The biv-wall sample plays the segmented surface (pass your own with
# --set input=FILE, and the file whose tag borders are the valve rings with
# --set rings_from=FILE): its tags are replaced by a single one, and the valve
# rings of the paper (taken there from the valve CAD files) are the two annuli
# between the base and each endocardium of the sample.  Tags of the result:
#   11 mitral annulus band, 12 tricuspid annulus band (|d| <= sigma from the ring),
#   then by connectivity of the rest: 1 epicardium + base, 21/22 the two endocardia.
#
#   cardiomesh run biventricular -o out/biv
#   cardiomesh run biventricular --set input=my_biv.vtp --set sigma=1.5 -o out/x
name: biventricular
description: valve-ring distances, clip-array, connectivity, per-tag mesh sizes, smoothing, remesh, tetmesh, fibres
vars:
  input: "@biv"        # the surface to tag: the sample below, or a file (--set input=my_biv.vtp)
  rings_from: "@biv"   # the surface whose tag borders 3|2 and 4|2 are the valve rings
  biv_size: 3.0        # edge length of the biv-wall sample (mm)
  sigma: 1.0           # annulus half-width (mm), the paper's 1 mm
  h_annulus: 0.75      # constant size on the annuli (mm): two elements across
  thick_alpha: 0.5     # size from thickness: h = 0.5 tau clipped to [0.5, 3] mm
  h_thick_min: 0.5     #   (two elements per thickness at least)
  h_thick_max: 3.0
  endo_curv: "curv:alpha=0.3,beta=-0.5,min=0.3,max=2"     # endocardium: min of a curvature term
  endo_thick: "thickness:alpha=0.5,min=0.3,max=2"         #   and a thickness term (Fig. 10)
  hausdorff: 0.05      # remeshing: largest distance to the tagged surface (mm)
  threads: 1           # tetmesh threads (0 = all cores)
  smooth: 20           # smoothing passes of h
  staircase: 0         # > 0: the sample surfaces as a segmentation of this voxel size gives them (mm): staircase, jagged tag borders and rings
steps:
  # the input: the idealised biventricular wall (tags 1 EPI, 2 BASE, 3 LV endo, 4 RV endo)
  - id: biv_raw
    run: sample
    in: biv-wall
    with: {size: "${biv_size}", staircase: "${staircase}"}
    ext: .vtp
  - id: biv   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@biv_raw"
    with: {size: "${biv_size}", surface-kind: segmentation}
    ext: .vtp
  # the valve rings (reference data) and the untagged surface
  - id: mv_ring
    run: rings
    in: ${rings_from}
    with: {between: "3,2"}
    ext: .vtp
  - id: tv_ring
    run: rings
    in: ${rings_from}
    with: {between: "4,2"}
    ext: .vtp
  - id: untagged
    run: tag constant
    in: ${input}
    with: {tag: 1}
  # distances to the valve rings
  - id: d_mv
    run: distance
    in: "@untagged"
    with: {to: "@mv_ring", name: d_mv}
  - id: d_tv
    run: distance
    in: "@d_mv"
    with: {to: "@tv_ring", name: d_tv}
  # 1. clip-array at sigma: one tag per valvular annulus
  - id: mv
    run: tag clip-array
    in: "@d_tv"
    with: {array: d_mv, value: "${sigma}", inside-tag: 11, outside-tag: 1}
  - id: tv
    run: tag clip-array
    in: "@mv"
    with: {array: d_tv, value: "${sigma}", inside-tag: 12, outside-tag: 1, exclude-tags: "11"}
  # 2. the annuli split the rest into epicardium, LV and RV endocardium
  - id: parts
    run: tag connectivity
    in: "@tv"
    with: {offset: 21, exclude-tags: "11,12"}
  # geometric quantities
  - id: thick
    run: thickness
    in: "@parts"
    with: {internal: "22", internal2: "21", external: "1", extend: harmonic}
  - id: curv
    run: curvature
    in: "@thick"
    with: {kind: mean, absolute: true, name: curv}
  # per-tag mesh size: thickness everywhere, thickness+curvature on the endocardia,
  # a constant on the annuli, then a smoothed copy hhat
  - id: h_all
    run: size array
    in: "@curv"
    with: {array: thickness, alpha: "${thick_alpha}", min: "${h_thick_min}", max: "${h_thick_max}", name: h}
  - id: h_endo
    run: size combine
    in: "@h_all"
    with:
      tags: "21,22"
      name: h
      term: ["${endo_curv}", "${endo_thick}"]
  - id: h_ann
    run: size constant
    in: "@h_endo"
    with: {tags: "11,12", value: "${h_annulus}", name: h, smooth-name: hhat, smooth-iterations: "${smooth}"}
    save: biv_sized.vtp
  # remesh the surface to hhat (tags kept, borders within the Hausdorff distance)
  - id: surface
    run: remesh
    in: "@h_ann"
    with: {size-array: hhat, hausdorff: "${hausdorff}"}
    save: biv_surface.vtp
  # the myocardium: tetrahedra sized by hhat, surface tags on the boundary
  - id: tets
    run: tetmesh
    in: "@surface"
    with: {size-array: hhat, engine: conforming, volume-tag: 100, threads: "${threads}"}
    save: biv_tets.vtu
  # rule-based fibres (LDRB) on the tetrahedra: LV endocardium 22, RV 21, the annuli as the base
  - id: fibres
    run: fibers
    in: "@tets"
    with: {base: "11,12", endo: "22", rv-endo: "21", epi: "1"}
    save: biv_fibres.vtu
