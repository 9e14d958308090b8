#!/usr/bin/env bash
# One step of one subject, for the cohort Makefile and Snakefile:
#   step.sh TARGET STEP -- COMMAND...
# Runs COMMAND with its output (stdout+stderr) in BUILD/SUBJECT/logs/STEP.log,
# prints one plain line "SUBJECT: STEP ok (1.2 s)" or
# "SUBJECT: STEP FAILED: <the command's one-line error>", and exits with the
# command's status.  Stale temporary files of TARGET left by a killed write
# (cardiomesh writes .NAME.XXXX.tmp.EXT, then renames) are removed first.
set -u
target=$1; step=$2; shift 3
dir=$(dirname "$target"); subject=$(basename "$dir")
name=$(basename "$target"); stem=${name%.*}; ext=${name##*.}
mkdir -p "$dir/logs"
rm -f "$dir"/."$stem".*.tmp."$ext"
log="$dir/logs/$step.log"
start=$(date +%s%N)
if "$@" >"$log" 2>&1; then
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  printf '%s: %s ok (%d.%01d s)\n' "$subject" "$step" $((ms / 1000)) $((ms % 1000 / 100))
else
  status=$?
  reason=$(grep -m1 '^error:' "$log" || tail -n1 "$log")
  echo "$subject: $step FAILED: ${reason#error: }"
  exit $status
fi
