# cardiomesh: `make demo` and `make test` each do all the set-up on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cardiomesh-installed
OUT ?= out

.PHONY: setup demo test bench docs clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,workflow]'
	touch $(STAMP)

demo: setup
	PATH="$(abspath $(VENV))/bin:$$PATH" bash examples/demo.sh $(OUT)

test: setup
	$(PY) -m pytest -q -p no:cacheprovider tests

bench: setup
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

# docs/commands.md: the built-in commands' --help (tests/test_docs.py fails when it is stale)
docs: setup
	$(PY) -m cardiomesh_cli.docs -o docs/commands.md

clean:
	rm -rf $(OUT) .pytest_cache
