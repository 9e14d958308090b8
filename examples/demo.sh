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
echo "demo outputs are in $OUT/"
