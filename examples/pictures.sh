#!/usr/bin/env bash
# Regenerate the README pictures of the example pipelines into examples/pictures/.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${1:-$HERE/pictures}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$OUT"
R="--size 900,600"
cardiomesh run lv-muscle -o "$WORK/lv" -q
cardiomesh render "$WORK/lv/lv_wall.vtp" -o "$OUT/lv_muscle_wall.png" --view left --edges $R -q
cardiomesh render "$WORK/lv/lv_thickened.vtp" -o "$OUT/lv_muscle_thickness.png" --color thickness $R -q
cardiomesh render "$WORK/lv/lv_hexes.vtu" -o "$OUT/lv_muscle_hexes.png" --clip 0,0,0:0,1,0 --edges $R -q
cardiomesh run biventricular -o "$WORK/biv" -q
cardiomesh render "$WORK/biv/biv_surface.vtp" -o "$OUT/biventricular_tags.png" --view top --edges $R -q
cardiomesh render "$WORK/biv/biv_sized.vtp" -o "$OUT/biventricular_hhat.png" --color hhat $R -q
cardiomesh render "$WORK/biv/biv_tets.vtu" -o "$OUT/biventricular_tets.png" --clip 10,0,-15:0,1,0 --edges $R -q
cardiomesh run two-chambers -o "$WORK/two" -q
cardiomesh render "$WORK/two/two_chambers.vtu" -o "$OUT/two_chambers.png" --clip 0,0,0:0,1,0 --edges $R -q
cardiomesh render "$WORK/two/fluid.vtu" -o "$OUT/two_chambers_fluid.png" --clip 0,0,0:0,1,0 --edges $R -q
cardiomesh run left-heart -o "$WORK/lh" -q
cardiomesh render "$WORK/lh/lv_ar_connected.vtp" -o "$OUT/left_heart_lv_ar.png" --view front --edges $R -q
cardiomesh render "$WORK/lh/lv_ar_reopened.vtp" -o "$OUT/left_heart_mitral.png" --view left --edges $R -q
cardiomesh render "$WORK/lh/left_heart.vtp" -o "$OUT/left_heart_surface.png" --view front --edges $R -q
cardiomesh render "$WORK/lh/fluid.vtu" -o "$OUT/left_heart_fluid.png" --clip=-7,0,0:0,1,0 --edges $R -q
# from a segmentation: the defective sample, then repaired and remeshed (README walkthrough)
cardiomesh sample seg-lv-defects -o "$WORK/cavity.vtp" -q
cardiomesh repair "$WORK/cavity.vtp" -o "$WORK/repaired.vtp" -q
cardiomesh remesh "$WORK/repaired.vtp" -o "$WORK/remeshed.vtp" --size 1.5 -q
cardiomesh render "$WORK/cavity.vtp" -o "$OUT/segmentation_defective.png" --edges $R -q
cardiomesh render "$WORK/remeshed.vtp" -o "$OUT/segmentation_remeshed.png" --edges $R -q
echo "pictures in $OUT"
