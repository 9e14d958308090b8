#!/usr/bin/env bash
# Print the first Python that passes the version test given as a Python expression on
# sys.version_info (e.g. 'v >= (3, 12)' or 'v[:2] == (3, 12)'), or nothing.
# Used by setup-fenics.sh and setup-vmtk.sh.
set -uo pipefail
TEST=${1:?a test on v = sys.version_info}
candidates=(python3.14 python3.13 python3.12)
for d in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3; do candidates+=("$d"); done
for c in "${candidates[@]}"; do
  if "$c" -c "import sys; v = sys.version_info; assert $TEST" >/dev/null 2>&1; then echo "$c"; exit 0; fi
done
