# Section 3.3 / Fig. 16 of Fedele & Quarteroni: a fluid-dynamics mesh of the left
# heart from three separate inner surfaces — the LV endocardium, the aortic root
# (AR) and the LA endocardium — divided by small gaps.
#
# The ventricle (lv-open, tag 1) has a single orifice at its base (x = -6,
# radius 9.6 mm) where both the mitral valve and the aortic root attach.  The
# aortic root is the tube sample (radius 3 mm) placed by 'transform
# --align-ring' 1 mm beyond the orifice, off-centre (z = +5) and tilted by 25
# degrees; the atrium (atrium-open, tag 2, its ring 3.6 mm in radius and its
# body wider) is placed 2 mm in front of the mitral orifice made below.
#
#   a) the three surfaces;  b) surface-connection LV + AR: the band (tag 3)
#   caps the mitral part of the orifice;  c) the band remeshed, the LV and the
#   AR told apart by connectivity (AR -> tag 4);  d) the mitral orifice
#   reopened: the band is clipped exactly where the signed distance to a
#   sphere of radius 3.6 mm centred on it is zero (tag 9), and tag 9 is removed;
#   e) surface-connection to the atrium (band tag 5), the aortic outlet capped
#   with a flat fan over its own ring (tag 6), band and cap remeshed;  f) the
#   conforming fluid mesh (volume tag 10).
# Tags: 1 LV, 2 LA, 3 LV-AR band, 4 AR, 5 mitral band (LV-LA), 6 aortic outlet.
# With --set staircase=VOXEL the rims are voxel staircases: connect surfaces first
# trims each jagged rim along the smooth curve just inside it (a note says so), so the
# bands are built between smooth rings (runs at 0.7-1.5 mm).
#
#   cardiomesh run left-heart -o out/left-heart --set size=0.8
# (size 1.0: 31.7k tetrahedra in 2.7 s; 0.5: 245k in 17 s, on 2 cores)
name: left-heart
description: LV + aortic root surface-connection, mitral orifice reopened by a signed-distance clip, atrium connected, fluid tetrahedral mesh
vars:
  size: 1.0          # edge length of the bands, the outlet cap and inside the blood pool (mm); LV, LA and AR keep their triangles
  mitral_radius: 3.6 # radius of the sphere that cuts the mitral orifice (mm)
  staircase: 0         # > 0: the sample surfaces as a segmentation of this voxel size gives them (mm): staircase, jagged tag borders and rings
steps:
  # a) the three inner surfaces
  - id: lv_raw
    run: sample
    in: lv-open
    with: {param: "r_short=10,r_long=22,size=1.5", staircase: "${staircase}"}
  - id: lv   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@lv_raw"
    with: {size: 1.5, surface-kind: segmentation}
  - id: ar_tube_raw
    run: sample
    in: tube
    with: {param: "radius=3,length=15,size=1.0", staircase: "${staircase}"}
  - id: ar_tube   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@ar_tube_raw"
    with: {size: 1.0, surface-kind: segmentation}
  - id: ar            # its ring at z = 0 (normal +z, into the tube) onto the LV orifice
    run: transform
    in: "@ar_tube"
    with: {align-ring: "near:0,0,0", to: "-7,0,5:-0.9063,0,0.4226"}
  - id: la_raw
    run: sample
    in: atrium-open
    with: {param: "r_short=5.5,r_long=8,cut=6,size=1.0", staircase: "${staircase}"}
  - id: la_sample   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@la_raw"
    with: {size: 1.0, surface-kind: segmentation}
  # b) LV + AR: the band also caps the mitral part of the orifice
  - id: lv_ar
    run: connect surfaces
    in: ["@lv", "@ar"]
    with: {ring2: "near:-7,0,5", tag: 3}
    save: lv_ar_connected.vtp
  # c) the band remeshed, LV and AR told apart
  - id: lv_ar_band
    run: remesh
    in: "@lv_ar"
    with: {tags: "3", size: "${size}"}
  - id: lv_ar_tagged
    run: tag connectivity
    in: "@lv_ar_band"
    with: {offset: 4}
  # d) the mitral orifice reopened by a signed-distance clip of the band
  - id: shell
    run: sample
    in: shell
    with: {param: "inner_radius=1,outer_radius=${mitral_radius},size=0.6"}
  - id: sphere0
    run: extract
    in: "@shell"
    with: {tags: "2", require-closed: true}
  - id: sphere
    run: transform
    in: "@sphere0"
    with: {translate: "-7,0,-4.3"}
    save: mitral_sphere.vtp
  - id: clipped
    run: tag clip-array
    in: "@lv_ar_tagged"
    with: {distance-to: "@sphere", signed: true, value: 0, inside-tag: 9, exclude-tags: "1,4"}
  - id: reopened
    run: extract
    in: "@clipped"
    with: {exclude-tags: "9"}
    save: lv_ar_reopened.vtp
  # e) the atrium in front of the mitral orifice, connected; the aortic outlet capped
  - id: la            # its ring 2 mm out along the mitral ring's normal, facing it
    run: transform
    in: "@la_sample"
    with: {align-ring: "R1", to: "-8.95,0,-4.27:-0.984,0,-0.179"}
  - id: left_heart
    run: connect surfaces
    in: ["@reopened", "@la"]
    with: {ring1: "near:-7,0,-4.3", tag: 5}
  - id: capped
    run: cap
    in: "@left_heart"
    with: {tag: 6, require-closed: true}
  - id: surface
    run: remesh
    in: "@capped"
    with: {tags: "3,5,6", size: "${size}"}
    save: left_heart.vtp
  # f) the fluid mesh
  - id: fluid
    run: tetmesh
    in: "@surface"
    with: {size: "${size}", volume-tag: 10, engine: conforming}
    save: fluid.vtu
