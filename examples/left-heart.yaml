# Section 3.3 of Fedele & Quarteroni, the atrium part: a left-heart fluid mesh
# from the left-ventricular and left-atrial endocardia, divided by a gap.
#
# The samples: lv-open (the LV endocardium, tag 1, open at its base ring) and
# atrium-open (the LA endocardium, tag 2, its ring facing the LV's across a
# 3 mm gap, tilted by 8 degrees).  The surface-connection joins the two rings
# with a band of n1 + n2 triangles (tag 3), the band alone is remeshed to the
# target size (the endocardia stay exactly as they are, so the result still
# conforms with them), and the closed blood pool is meshed conformingly
# (volume tag 10).
#
# The aortic-root steps of Section 3.3 (connect the LV with the aortic root,
# reopen the mitral orifice by a signed-distance clip) need an aortic root
# placed on the ventricle's outflow, which the bundled samples do not provide.
#
#   cardiomesh run examples/left-heart.yaml -o out/left-heart --set size=1.0
name: left-heart
description: LV and LA endocardia joined by surface-connection, the band remeshed, fluid tetrahedral mesh
vars:
  size: 1.5        # edge length inside the blood pool (mm)
  band_tag: 3
steps:
  - id: lv
    run: sample
    in: lv-open
  - id: la
    run: sample
    in: atrium-open
  - id: joined
    run: connect surfaces
    in: ["@lv", "@la"]
    with: {tag: "${band_tag}"}
    save: lv_la_connected.vtp
  - id: band
    run: remesh
    in: "@joined"
    with: {tags: "${band_tag}", size: "${size}"}
    save: lv_la.vtp
  - id: fluid
    run: tetmesh
    in: "@band"
    with: {size: "${size}", volume-tag: 10, engine: conforming}
    save: fluid.vtu
