# Section 2.4.1 / Fig. 11 of Fedele & Quarteroni: two chamber muscle meshes joined
# by mesh-connection at their annuli.
#
# The ventricle is the sample LV wall (tags 5 base annulus, 6 endocardium,
# 7 epicardium; apex +x, base x = -6).  The "atrium" is a smaller cap of the same
# ellipsoidal family cut at x = +9, mirrored through the origin (so its annulus
# lies at x = -9, facing the ventricle's across a 3 mm gap), re-oriented outward
# and retagged 15/16/17.  Both are meshed conformingly, then connected: the
# annuli (5 and 15) are paired ring by ring, the two walls between the rings are
# made by the surface connection (tags 18 outer, 19 inner), the closed surface
# between them is meshed and the three meshes are merged.
# Result volume tags: 8 ventricle, 9 atrium, 10 connecting ring of tissue;
# then the conforming fluid mesh of the blood pool inside (volume tag 20).
#
# With --set staircase=VOXEL both walls are segmentation-like; before meshing, the
# base of each is re-cut by its valve plane base_trim above the voxel layer and its
# annulus rebuilt as a surface-connection band between the two planar rings (see the
# steps *_cut .. *_rebased), so mesh-connection gets smooth annulus rings (runs at
# 0.6-1.5 mm; the walls are base_trim shorter, the gap base_trim wider on each side).
#
#   cardiomesh run two-chambers -o out/two --set size=1.5
name: two-chambers
description: two single-chamber muscle meshes joined by mesh-connection (conforming, three volume tags), and the conforming fluid mesh of their inner surfaces
vars:
  size: 2.5          # edge length of every mesh (mm)
  atrium_cut: 9.0    # the atrium cap is cut at x = +atrium_cut, then mirrored to x = -atrium_cut
  base_trim: 2.0     # with a staircase: each wall's bumpy base voxel layer is cut off this far above the valve plane (mm)
  staircase: 0         # > 0: the sample surfaces as a segmentation of this voxel size gives them (mm): staircase, jagged tag borders and rings
steps:
  - id: lv_surface_raw
    run: sample
    in: lv-wall
    with: {size: "${size}", staircase: "${staircase}"}
  - id: lv_surface   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@lv_surface_raw"
    with: {size: "${size}", surface-kind: segmentation}
  # A segmentation's base is a voxel layer cut by the valve plane: where the plane
  # falls on voxel centres the layer is half filled, the base is bumpy by a voxel and
  # its tag borders (the annulus rings) wander across it; a band built from such rings
  # crosses the annulus.  So the base is re-cut exactly by the plane base_trim above it
  # (clip-array on the distance to a flat disk in the plane: planar, smooth rings) and
  # the annulus rebuilt between the two rings by the surface connection (§2.1.1 band).
  - id: lv_disk   # a large flat disk in the valve plane x = -6 (lv-epi's base cap)
    run: sample
    in: lv-epi
    with: {param: "r_epi_short=30,r_epi_long=60,r_endo_short=20,r_endo_long=50,base=-6,size=15"}
  - id: lv_plane
    run: extract
    in: "@lv_disk"
    with: {tags: "102"}
  - id: lv_cut
    run: tag clip-array
    when: "${staircase}"
    in: "@lv_surface"
    with: {distance-to: "@lv_plane", value: "${base_trim}", inside-tag: 99, snap: 0.05}
  - id: lv_open
    run: extract
    when: "${staircase}"
    in: "@lv_cut"
    with: {exclude-tags: "99"}
  - id: lv_endo_open
    run: extract
    when: "${staircase}"
    in: "@lv_open"
    with: {tags: "6"}
  - id: lv_epi_open
    run: extract
    when: "${staircase}"
    in: "@lv_open"
    with: {tags: "7"}
  - id: lv_annulus
    run: connect surfaces
    when: "${staircase}"
    in: ["@lv_epi_open", "@lv_endo_open"]
    with: {tag: 5}
  - id: lv_rebased
    run: remesh
    when: "${staircase}"
    in: "@lv_annulus"
    with: {tags: "5", size: "${size}"}
  - id: lv
    run: tetmesh
    in: "@lv_rebased"
    with: {size: "${size}", volume-tag: 8, engine: conforming}
    save: lv_tets.vtu
  - id: la_cap_raw
    run: sample
    in: lv-wall
    with: {size: "${size}", param: "base=${atrium_cut},r_endo_short=7.5,r_epi_short=11.5", staircase: "${staircase}"}
  - id: la_cap   # a staircase is remeshed first, as a segmentation would be
    run: remesh
    when: "${staircase}"
    in: "@la_cap_raw"
    with: {size: "${size}", surface-kind: segmentation}
  # the atrium cap's base re-cut the same way (its valve plane x = +atrium_cut, before the mirroring)
  - id: la_disk
    run: sample
    in: lv-epi
    with: {param: "r_epi_short=30,r_epi_long=60,r_endo_short=20,r_endo_long=50,base=${atrium_cut},size=15"}
  - id: la_plane
    run: extract
    in: "@la_disk"
    with: {tags: "102"}
  - id: la_cut
    run: tag clip-array
    when: "${staircase}"
    in: "@la_cap"
    with: {distance-to: "@la_plane", value: "${base_trim}", inside-tag: 99, snap: 0.05}
  - id: la_open
    run: extract
    when: "${staircase}"
    in: "@la_cut"
    with: {exclude-tags: "99"}
  - id: la_endo_open
    run: extract
    when: "${staircase}"
    in: "@la_open"
    with: {tags: "6"}
  - id: la_epi_open
    run: extract
    when: "${staircase}"
    in: "@la_open"
    with: {tags: "7"}
  - id: la_annulus
    run: connect surfaces
    when: "${staircase}"
    in: ["@la_epi_open", "@la_endo_open"]
    with: {tag: 5}
  - id: la_rebased
    run: remesh
    when: "${staircase}"
    in: "@la_annulus"
    with: {tags: "5", size: "${size}"}
  - id: la_mirrored
    run: convert
    in: "@la_rebased"
    with: {scale: -1}
  - id: la_outward      # the point reflection turned the normals inward
    run: repair
    in: "@la_mirrored"
  - id: la_endo
    run: tag constant
    in: "@la_outward"
    with: {tag: 16, exclude-tags: "5,7"}
  - id: la_base
    run: tag constant
    in: "@la_endo"
    with: {tag: 15, exclude-tags: "16,7"}
  - id: la_epi
    run: tag constant
    in: "@la_base"
    with: {tag: 17, exclude-tags: "15,16"}
  - id: la
    run: tetmesh
    in: "@la_epi"
    with: {size: "${size}", volume-tag: 9, engine: conforming}
    save: la_tets.vtu
  - id: joined
    run: connect meshes
    in: ["@lv", "@la"]
    with: {tags1: "5", tags2: "15", size: "${size}", volume-tags: "8,9,10", wall-tags: "18,19"}
    save: two_chambers.vtu
  # The conforming fluid mesh of Fig. 11 (right): the joined mesh's inner
  # boundary — endocardia 6 and 16 and the inner connection wall 19 — is one
  # closed surface (each chamber is a cup closed at its apex), so no cap is
  # needed.  Its triangles are exactly the muscle's inner boundary triangles;
  # the conforming engine keeps every one of them, so the fluid mesh (volume tag
  # 20) and the muscle mesh share the wall triangle for triangle.
  - id: cavity
    run: extract
    in: "@joined"
    with: {tags: "6,16,19", require-closed: true}
    save: cavity.vtp
  - id: fluid
    run: tetmesh
    in: "@cavity"
    with: {size: "${size}", volume-tag: 20, engine: conforming}
    save: fluid.vtu
