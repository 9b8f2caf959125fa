# vbikit: every target creates .venv itself on a fresh machine (Python 3.11+).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TSTAMP := $(VENV)/.installed-test

.PHONY: run test lint bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	touch $@

$(TSTAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test,dask]'
	touch $(STAMP) $@

run: $(STAMP)
	$(PY) -m vbikit.simulate.warm
	$(VENV)/bin/vbikit paper --out results/paper

test: $(TSTAMP)
	$(PY) -m vbikit.simulate.warm
	$(PY) -m pytest -q -n auto --dist worksteal

lint: $(TSTAMP)
	$(VENV)/bin/ruff check src tests benchmarks

bench: $(TSTAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) results build src/*.egg-info
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete  # numba's cache: stale after a helper's file changes
