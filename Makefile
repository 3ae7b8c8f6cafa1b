# Two commands on a fresh machine with Python 3.11+: `make demo` and `make test`.
# Both create .venv when it is missing (or when pyproject.toml changed).
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: demo test test-stress lint bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11+ is needed (set PYTHON=...)")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/nsf-gcs demo --out runs/demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# Three xdist workers: the MAVSDK interop tests one after the other on one of them, the rest
# shared by the other two (tests/conftest.py).
PYTEST = $(BIN)/pytest -n 3 --dist loadgroup

test: lint
	$(PYTEST)

# The test command with two CPU hogs beside it: lockstep makes the suite indifferent to load.
test-stress: lint
	@$(PYTHON) -c 'while True: pass' & h1=$$!; $(PYTHON) -c 'while True: pass' & h2=$$!; \
	trap 'kill $$h1 $$h2 2>/dev/null' EXIT; $(PYTEST)

bench: $(STAMP)
	@for f in benchmarks/*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) runs .mypy_cache .pytest_cache .ruff_cache
