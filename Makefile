# cardiomesh: `make demo` and `make test` each do all the set-up on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cardiomesh-installed
OUT ?= out

.PHONY: setup bytecode demo test test-ldrb bench bench-vmtk docs clean

setup: $(STAMP)

# DOLFINx as a test client (tests/test_dolfinx.py): its wheels are for Python >= 3.12,
# so it lives in a venv of its own; without one the module is skipped (and says so)
FENICS_VENV ?= .venv-fenics
FENICS_STAMP := $(FENICS_VENV)/.installed
$(FENICS_STAMP): scripts/setup-fenics.sh
	bash scripts/setup-fenics.sh $(FENICS_VENV)

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,workflow]'
	$(MAKE) --no-print-directory bytecode
	touch $(STAMP)

# the package's bytecode, as an installed wheel has it (pip compiles a wheel's modules; an
# editable install's are compiled on first import, and not at all where PYTHONDONTWRITEBYTECODE
# is set: then every command recompiles cardiomesh, ~40 ms of each start)
bytecode:
	$(PY) -m compileall -q cardiomesh_cli plugins

demo: setup
	PATH="$(abspath $(VENV))/bin:$$PATH" bash examples/demo.sh $(OUT)

test: setup $(FENICS_STAMP)
	$(PY) -m pytest -q -p no:cacheprovider tests

# the LDRB fibres of fenicsx-ldrb on a cardiomesh mesh (2-4 minutes: installs and JIT)
test-ldrb: setup $(FENICS_STAMP)
	$(FENICS_VENV)/bin/pip install -q fenicsx-ldrb packaging
	$(PY) -m pytest -q -p no:cacheprovider tests/test_dolfinx.py
	$(PY) -m pytest -q -p no:cacheprovider tests/test_fibers.py -k fenicsx

bench: setup bytecode
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

# the same, side by side with vmtk 1.5.2 (installed into .venv-vmtk, Python 3.12)
VMTK_VENV ?= .venv-vmtk
$(VMTK_VENV)/.installed: scripts/setup-vmtk.sh
	bash scripts/setup-vmtk.sh $(VMTK_VENV)

bench-vmtk: setup bytecode $(VMTK_VENV)/.installed
	for b in benchmarks/bench_*.py; do CARDIOMESH_VMTK_PYTHON=$(abspath $(VMTK_VENV))/bin/python $(PY) $$b || exit 1; done

# docs/commands.md: the built-in commands' --help (tests/test_docs.py fails when it is stale)
docs: setup
	$(PY) -m cardiomesh_cli.docs -o docs/commands.md

clean:
	rm -rf $(OUT) .pytest_cache
