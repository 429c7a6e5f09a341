# Make targets are what users and CI run.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: install test lint bench examples clean

install:  ## create .venv, install mftg with its dev extras, compile its numba kernels once
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	$(BIN)/python -m mftg_cli.runtime.warmup

test:  ## run the test suite
	$(BIN)/pytest

lint:  ## ruff and mypy
	$(BIN)/ruff check mftg_cli tests bench
	$(BIN)/mypy

bench:  ## speed benchmarks (numbers go into the README)
	$(BIN)/python bench/run.py

examples:  ## solve every game in games/ into results/ and print each summary
	@set -e; for g in games/*.yaml; do echo "== $$g"; $(BIN)/mftg solve $$g; done

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache results/*.h5
