#!/usr/bin/env bash
# vmtk 1.5.2 (the reference the benchmarks compare with) in a Python 3.12 venv of its
# own: its PyPI wheels are for CPython 3.12.  The benchmarks run vmtk's scripts through
# CARDIOMESH_VMTK_PYTHON=VENV/bin/python; without it they print cardiomesh's figures only.
# Not needed by the tests or the demo.
set -uo pipefail
VENV=${1:-.venv-vmtk}
candidates=(python3.12)
for d in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3; do candidates+=("$d"); done
PY=
for c in "${candidates[@]}"; do
  if "$c" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then PY=$c; break; fi
done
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
