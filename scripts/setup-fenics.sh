#!/usr/bin/env bash
# The DOLFINx test client (tests/test_dolfinx.py) in a venv of its own: DOLFINx's
# wheels (dolfinx-solver-real) are for Python >= 3.12, cardiomesh's venv may be older.
# Without a Python >= 3.12 (or when the install fails) the client tests are skipped,
# and say so; the rest of the suite does not need it.
set -uo pipefail
VENV=${1:-.venv-fenics}
candidates=(python3.14 python3.13 python3.12)
for d in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3; do candidates+=("$d"); done
PY=
for c in "${candidates[@]}"; do
  if "$c" -c 'import sys; assert sys.version_info >= (3, 12)' >/dev/null 2>&1; then PY=$c; break; fi
done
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
