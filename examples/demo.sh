#!/usr/bin/env bash
# The demo: runs the main job on sample data that cardiomesh makes itself, and
# writes into OUT.  Nothing outside the repository (or the installed package) is read.
set -euo pipefail
OUT=${1:-out}
mkdir -p "$OUT"
# an idealised LV wall (tags 5 BASE, 6 ENDO, 7 EPI) and its tetrahedral myocardium (tag 8)
cardiomesh sample lv-wall -o "$OUT/lv_wall.vtp"
cardiomesh info "$OUT/lv_wall.vtp"
cardiomesh check "$OUT/lv_wall.vtp"
cardiomesh convert "$OUT/lv_wall.vtp" "$OUT/lv_wall.msh"
cardiomesh sample lv-tets -o "$OUT/lv_wall_tets.mesh"
cardiomesh convert "$OUT/lv_wall_tets.mesh" "$OUT/lv_wall_tets.vtu"
cardiomesh info "$OUT/lv_wall_tets.vtu"

# The paper's Section 3.2 pipeline (biventricular tagging and sizing, then the
# tetrahedral myocardium) in one process; pictures and a QC report of the result.
# (a packaged pipeline, run by name on the biv-wall sample; --set input=FILE for your own)
cardiomesh run biventricular -o "$OUT/biventricular"
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/tags.png" --view top --edges
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/tags_iso.png"
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/size.png" --color hhat
cardiomesh render "$OUT/biventricular/biv_tets.vtu" -o "$OUT/biventricular/tets_clip.png" --clip 10,0,-15:0,1,0 --edges
cardiomesh report "$OUT/biventricular/biv_sized.vtp" "$OUT/biventricular/biv_surface.vtp" "$OUT/biventricular/biv_tets.vtu" \
  -o "$OUT/biventricular/report.html" --size-array hhat --title "Biventricular pipeline (Section 3.2)"
echo "pipeline outputs, pictures and report are in $OUT/biventricular/"

# From a segmentation: a cavity with the defects CT/MR surfaces have
# (check -> repair -> remesh -> tetmesh; the README's walkthrough)
mkdir -p "$OUT/segmentation"
cardiomesh sample seg-lv-defects -o "$OUT/segmentation/cavity.vtp"
cardiomesh check "$OUT/segmentation/cavity.vtp" || echo "(exit $?: the defects above are expected)"
cardiomesh repair "$OUT/segmentation/cavity.vtp" -o "$OUT/segmentation/repaired.vtp"
cardiomesh remesh "$OUT/segmentation/repaired.vtp" --size 1.5 -o "$OUT/segmentation/remeshed.vtp"
cardiomesh tetmesh "$OUT/segmentation/remeshed.vtp" --size 1.5 -o "$OUT/segmentation/cavity.vtu"
cardiomesh render "$OUT/segmentation/remeshed.vtp" -o "$OUT/segmentation/remeshed.png" --edges
echo "demo outputs are in $OUT/"
