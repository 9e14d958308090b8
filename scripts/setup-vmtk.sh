#!/usr/bin/env bash
# vmtk 1.5.2 (the reference the benchmarks compare with) in a Python 3.12 venv of its
# own: its PyPI wheels are for CPython 3.12.  The benchmarks run vmtk's scripts through
# CARDIOMESH_VMTK_PYTHON=VENV/bin/python; without it they print cardiomesh's figures only.
# Not needed by the tests or the demo.
set -uo pipefail
VENV=${1:-.venv-vmtk}
PY=$(bash "$(dirname "$0")/find-python.sh" 'v[:2] == (3, 12)')
if [ -z "$PY" ]; then
  echo "setup-vmtk: no Python 3.12 found: the benchmarks will run without vmtk" >&2
  exit 0
fi
if "$PY" -m venv "$VENV" && "$VENV/bin/pip" install -q vmtk==1.5.2 \
    && "$VENV/bin/python" -c "from vmtk import vmtkscripts" >/dev/null 2>&1; then
  touch "$VENV/.installed"
  echo "setup-vmtk: vmtk 1.5.2 in $VENV: export CARDIOMESH_VMTK_PYTHON=$(cd "$VENV" && pwd)/bin/python"
else
  echo "setup-vmtk: installing vmtk 1.5.2 into $VENV failed: the benchmarks will run without vmtk" >&2
  rm -rf "$VENV"
fi
