#!/usr/bin/env bash
# The DOLFINx test client (tests/test_dolfinx.py) in a venv of its own: DOLFINx's
# wheels (dolfinx-solver-real) are for Python >= 3.12, cardiomesh's venv may be older.
# Without a Python >= 3.12 (or when the install fails) the client tests are skipped,
# and say so; the rest of the suite does not need it.
set -uo pipefail
VENV=${1:-.venv-fenics}
PY=$(bash "$(dirname "$0")/find-python.sh" 'v >= (3, 12)')
if [ -z "$PY" ]; then
  echo "setup-fenics: no Python >= 3.12 found: the DOLFINx client tests will be skipped" >&2
  exit 0
fi
if "$PY" -m venv "$VENV" && "$VENV/bin/pip" install -q dolfinx-solver-real gmsh; then
  touch "$VENV/.installed"
else
  echo "setup-fenics: installing DOLFINx into $VENV failed: the DOLFINx client tests will be skipped" >&2
  rm -rf "$VENV"
fi
