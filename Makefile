# Make targets are what users and CI run.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: install warmup test test-slow test-all lint bench examples figures clean

install:  ## create .venv, install mftg with its dev extras, compile the quick start's numba kernels
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	@# --no-compile: the libraries' modules are byte-compiled when first imported instead of all
	@# at install (34 s instead of 79 s here); an editable install skips mftg's own, done next
	$(BIN)/pip install --quiet --no-compile -e '.[dev]'
	$(BIN)/python -m compileall -q mftg_cli  # PYTHONDONTWRITEBYTECODE may forbid it at import
	@echo "mftg: compiling the quick start's numba kernels into numba's cache (under a minute on 2 cores; the others compile when a game first needs them, or all at once with make warmup)..."
	$(BIN)/python -m mftg_cli.runtime.warmup --quick

warmup:  ## compile every numba kernel into numba's cache (2.5 min after make install on 2 cores; then 3 s)
	$(BIN)/python -m mftg_cli.runtime.warmup

# Tests run on every core (pytest-xdist; TEST_JOBS=1 runs them in one process). `make test` is the
# quick suite (2 min 59 s here, 2 min 5 s on a fresh clone in CI, 2026-12-22), `make test-slow`
# the long-running checks (marker `slow`), and `make test-all` both: CI runs both. Each runs
# `make warmup` first (2 s when the kernels are cached).
TEST_JOBS ?= auto
PYTEST = $(BIN)/pytest -n $(TEST_JOBS) --dist worksteal --durations=15 --durations-min=1.0

test: warmup  ## the quick suite (all but the `slow` marker); the 15 slowest tests are listed at the end
	$(PYTEST) -m "not slow"

test-slow: warmup  ## the long-running checks: reference solves of 3-state games, clusters, kills, limits
	$(PYTEST) -m slow

test-all: warmup  ## every test
	$(PYTEST)

lint:  ## ruff and mypy
	$(BIN)/ruff check mftg_cli tests bench
	$(BIN)/mypy

bench:  ## speed benchmarks (numbers go into the README)
	$(BIN)/python bench/run.py

# Games past the grid (issue 29): `mftg solve` refuses their joint grid for memory; `mftg certify`
# judges strategies for them. `make examples` skips them with a note.
PAST_GRID := games/battlefield.yaml
examples:  ## solve every game in games/ into results/ and print each summary
	@set -e; for g in games/*.yaml; do \
	  case " $(PAST_GRID) " in *" $$g "*) echo "== $$g: skipped: past the grid (mftg solve refuses it for memory; see mftg certify)"; continue;; esac; \
	  echo "== $$g"; $(BIN)/mftg solve $$g; done

# `make figures`: the paper's numerical figures in results/figures/ (issue 11). Results files are
# solved when missing or older than their game. The gap's reference: `coordinator` (the default
# of `mftg gap`) or `finite` (J^{N*}: the paper's Example 2 deviation figure, the default here).
GAP_REFERENCE ?= finite
GAP_REFERENCE_OPT = $(if $(filter-out coordinator,$(GAP_REFERENCE)),--reference $(GAP_REFERENCE))
FIG := results/figures

results/example1-r500.h5: games/example1.yaml
	$(BIN)/mftg solve $< -o $@ -q
results/example2-r100.h5: games/example2.yaml
	$(BIN)/mftg solve $< -o $@ -q
results/pairwise-r20.h5: games/pairwise.yaml
	$(BIN)/mftg solve $< -o $@ -q
results/example1_discounted-r200.h5: games/example1_discounted.yaml
	$(BIN)/mftg solve $< -o $@ -q

results/lq_pursuit.h5: games/lq_pursuit.yaml
	$(BIN)/mftg solve $< -o $@ -q
figures: results/lq_pursuit.h5  # linear-quadratic teams (issue 30): closed form, milliseconds
figures: results/example1-r500.h5 results/example2-r100.h5 results/pairwise-r20.h5 results/example1_discounted-r200.h5  ## the paper's figures into results/figures/
	@mkdir -p $(FIG)
	$(BIN)/mftg plot results/example1-r500.h5 values -o $(FIG)/example1-values.png
	$(BIN)/mftg plot results/example1-r500.h5 reachable -o $(FIG)/example1-reachable.png
	$(BIN)/mftg plot results/example1-r500.h5 trajectory -o $(FIG)/example1-trajectory.png
	$(BIN)/mftg plot results/example2-r100.h5 values --slice x1=0.7071067811865476 -o $(FIG)/example2-values.png
	$(BIN)/mftg gap results/example2-r100.h5 $(GAP_REFERENCE_OPT) --plot $(FIG)/example2-gap.png
	$(BIN)/mftg plot results/pairwise-r20.h5 values -o $(FIG)/pairwise-values.png
	$(BIN)/mftg plot results/pairwise-r20.h5 reachable -o $(FIG)/pairwise-reachable.png
	$(BIN)/mftg plot results/example1_discounted-r200.h5 trajectory -o $(FIG)/example1_discounted-trajectory.png
	$(BIN)/mftg plot results/example1_discounted-r200.h5 convergence -o $(FIG)/example1_discounted-convergence.png
	$(BIN)/mftg plot results/lq_pursuit.h5 trajectory -o $(FIG)/lq_pursuit-trajectory.png
	$(BIN)/mftg gap results/lq_pursuit.h5 --side both --plot $(FIG)/lq_pursuit-gap.png -q

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache results/*.h5
