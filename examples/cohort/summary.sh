#!/usr/bin/env bash
# summary.sh BUILD SUBJECTS_DIR FINAL_STEP...: one line per subject — done, or the
# step that failed (or was not reached) and its one-line reason from the logs.
set -u
build=$1; subjects=$2; shift 2
steps=("$@")
ok=0; failed=0
printf '%-24s %-8s %s\n' subject status detail
printf '%-24s %-8s %s\n' ------- ------ ------
for f in "$subjects"/*.vtp; do
  [ -e "$f" ] || continue
  s=$(basename "$f" .vtp)
  missing=""
  for t in "${steps[@]}"; do
    [ -s "$build/$s/$t" ] || { missing=$t; break; }
  done
  if [ -z "$missing" ]; then
    printf '%-24s %-8s %s\n' "$s" done "${steps[*]}"
    ok=$((ok + 1))
  else
    reason="not built: $missing"
    for log in "$build/$s"/logs/*.log; do
      [ -e "$log" ] || continue
      line=$(grep -m1 '^error:' "$log") || continue
      reason="$(basename "$log" .log): ${line#error: }"
      break
    done
    printf '%-24s %-8s %s\n' "$s" FAILED "$reason"
    failed=$((failed + 1))
  fi
done
echo "$ok done, $failed failed"
