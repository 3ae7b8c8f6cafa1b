# Two commands on a fresh machine with Python 3.11+: `make demo` and `make test`.
# Both create .venv when it is missing (or when pyproject.toml changed).
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: demo test test-stress lint bench compiled test-compiled clean

# Some environments set PYTHONDONTWRITEBYTECODE (this machine's does): then none of the ~100
# Python processes of the suite would keep the bytecode it compiled from our sources, and each
# compiled them anew (~30 s of CPU in all). Python's default is to cache it; let it.
unexport PYTHONDONTWRITEBYTECODE

# pip byte-compiles what it installs on one core (~30 s here); compileall does it on every
# core, without the pymavlink dialects no code of ours imports (40 MB of generated Python).
UNUSED_DIALECTS = 'pymavlink/dialects/v10/|pymavlink/dialects/v20/(?!(common|development|ardupilotmega)\.py)'

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11+ is needed (set PYTHON=...)")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q --no-compile -e '.[dev]'
	$(BIN)/python -m compileall -q -j 0 -x $(UNUSED_DIALECTS) $(VENV)/lib
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/nsf-gcs demo --out runs/demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# Three xdist workers: the MAVSDK interop tests one after the other on one of them, the rest
# shared by the other two (tests/conftest.py).
PYTEST_ARGS = -n 3 --dist loadgroup
PYTEST = $(BIN)/pytest $(PYTEST_ARGS)

test: lint
	$(PYTEST)

# The test command with two CPU hogs beside it: lockstep makes the suite indifferent to load.
test-stress: lint
	@$(PYTHON) -c 'while True: pass' & h1=$$!; $(PYTHON) -c 'while True: pass' & h2=$$!; \
	trap 'kill $$h1 $$h2 2>/dev/null' EXIT; $(PYTEST)

# The optional compiled build (docs/compiled.md): the hot modules compiled with mypyc, installed
# in a venv of its own that borrows .venv's dependencies. A snapshot, like any install: rebuilt
# when a source file is newer than it. Needs a C compiler; 1.5-3 min here.
CVENV   ?= .venv-compiled
CSTAMP   = $(CVENV)/.installed
SOURCES := $(shell find lockstep nsf_gcs sitl configs -name '*.py' -o -name '*.toml') setup.py \
           tools/build_compiled.py

$(CSTAMP): $(STAMP) pyproject.toml $(SOURCES)
	$(BIN)/python tools/build_compiled.py $(CVENV)
	@touch $(CSTAMP)

compiled: $(CSTAMP)

# The suite against the compiled build. PYTHONSAFEPATH: no process of it (xdist workers, the
# flights it starts) may import the checkout's plain packages from the working directory.
test-compiled: lint $(CSTAMP)
	PYTHONSAFEPATH=1 $(CVENV)/bin/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	@for f in benchmarks/*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) $(CVENV) runs .mypy_cache .pytest_cache .ruff_cache
