# Quick start: `make demo` reproduces the thesis into out/, `make test` runs the tests.
# Each target creates (or reuses) its own virtual environment in .venv.
# `make demo JOBS=N` runs the simulations on N worker processes (default: all cores).
PYTHON ?= python3
JOBS ?=
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hydrobs-installed

.PHONY: demo test test-all bench docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/hydrobs reproduce all --out out $(if $(JOBS),--jobs $(JOBS))

test: $(STAMP)
	$(PY) -m pytest -q

test-all: $(STAMP)
	$(PY) -m pytest -q -m ""

bench: $(STAMP)
	$(PY) bench/bench_leg.py

# The documentation site into site/ (strict: a broken link, reference or missing page fails).
docs: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict -d site

clean:
	rm -rf $(VENV) out test-artifacts site .cache
