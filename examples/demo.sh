#!/usr/bin/env bash
# The demo: runs the main job on the bundled sample data and writes into OUT.
set -euo pipefail
OUT=${1:-out}
mkdir -p "$OUT"
DATA=${CARDIOMESH_DATA:-$(cd "$(dirname "$0")/.." && pwd)/../shared/data}
cardiomesh info "$DATA/lv_ellipsoid_wall.vtp"
cardiomesh check "$DATA/lv_ellipsoid_wall.vtp"
cardiomesh convert "$DATA/lv_ellipsoid_wall.vtp" "$OUT/lv_wall.msh"
cardiomesh convert "$DATA/lv_ellipsoid_wall.mesh" "$OUT/lv_wall_tets.vtu"
cardiomesh info "$OUT/lv_wall_tets.vtu"

# The paper's Section 3.2 pipeline (biventricular tagging and sizing, then the
# tetrahedral myocardium) in one process; pictures and a QC report of the result.
cardiomesh run "$(dirname "$0")/biventricular.yaml" --set data="$DATA" -o "$OUT/biventricular"
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/tags.png" --view top --edges
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/tags_iso.png"
cardiomesh render "$OUT/biventricular/biv_sized.vtp" -o "$OUT/biventricular/size.png" --color hhat
cardiomesh render "$OUT/biventricular/biv_tets.vtu" -o "$OUT/biventricular/tets_clip.png" --clip 10,0,-15:0,1,0 --edges
cardiomesh report "$OUT/biventricular/biv_sized.vtp" "$OUT/biventricular/biv_surface.vtp" "$OUT/biventricular/biv_tets.vtu" \
  -o "$OUT/biventricular/report.html" --size-array hhat --title "Biventricular pipeline (Section 3.2)"
echo "pipeline outputs, pictures and report are in $OUT/biventricular/"
echo "demo outputs are in $OUT/"
