# Quick start: `make demo` reproduces the thesis into out/, `make test` runs the tests.
# Each target creates (or reuses) its own virtual environment in .venv.
# `make demo JOBS=N` runs the simulations on N worker processes (default: all cores).
PYTHON ?= python3
JOBS ?=
VENV ?= .venv
PY := $(VENV)/bin/python
comma := ,
STAMP := $(VENV)/.hydrobs-installed
DEMO_STAMP := $(VENV)/.hydrobs-demo-installed

.PHONY: install demo test test-all bench docs clean mutation

# Installs go through uv (from PyPI, into the venv: it fetches and unpacks in parallel, a
# fifth of pip's time for the same versions), put there by the venv's pip or, in a venv made
# without pip, by the base Python's (pip --python); pip does the same install where uv cannot.
define pip_install
{ { $(PY) -m pip --version >/dev/null 2>&1 && \
    $(PY) -m pip install -q --disable-pip-version-check uv; } || \
  $(PYTHON) -m pip --python $(PY) install -q --disable-pip-version-check uv; } && \
  $(VENV)/bin/uv pip install -q --python $(PY) --compile-bytecode -e "$(1)" || \
  { { $(PY) -m pip --version >/dev/null 2>&1 || $(PY) -m ensurepip -q; } && \
    $(PY) -m pip install -q --disable-pip-version-check -e "$(1)"; }
endef

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(call pip_install,.[all$(comma)test])
	touch $(STAMP) $(DEMO_STAMP)

# The main job needs only the [demo] extra (compiled laws, figures, playback): a third of the
# full environment's install, in a venv made without pip (its ensurepip alone takes 7 s; make
# install adds pip). An environment that has everything already (make install / make test)
# serves it as it is.
$(DEMO_STAMP): pyproject.toml
	@if [ -f $(STAMP) ] && [ $(STAMP) -nt pyproject.toml ]; then :; else \
	  $(PYTHON) -m venv --without-pip $(VENV) && { $(call pip_install,.[demo]); }; fi
	touch $(DEMO_STAMP)

# Only the environment (.venv with hydrobs, every optional part and the test tools), nothing run.
install: $(STAMP)

demo: $(DEMO_STAMP)
	$(VENV)/bin/hydrobs reproduce all --out out $(if $(JOBS),--jobs $(JOBS))

# `make test` runs the tests on TEST_JOBS processes (pytest-xdist, each test file on one of
# them; default: the cores, at most 4); TEST_JOBS=0 runs them all in one process.
TEST_JOBS ?= $(shell $(PYTHON) -c "import os; a = getattr(os, 'sched_getaffinity', None); \
  print(min(4, len(a(0)) if a else os.cpu_count() or 1))")

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadfile

test-all: $(STAMP)
	$(PY) -m pytest -q -m "" -n $(TEST_JOBS) --dist loadfile

bench: $(STAMP)
	$(PY) bench/bench_leg.py

# The documentation site into site/ (strict: a broken link, reference or missing page fails).
docs: $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check -e ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict -d site

# Mutation testing of the laws (LONG: about 10 s per mutant, one to two hours for every
# target; see tools/mutation.py). Select with MUTATION_ARGS, e.g.
# `make mutation MUTATION_ARGS="--files estimation/levant.py"` or "--sample 20".
MUTATION_ARGS ?=
mutation: $(STAMP)
	$(PY) tools/mutation.py --out tools/mutation_results.json $(MUTATION_ARGS)

clean:
	rm -rf $(VENV) out test-artifacts site .cache
