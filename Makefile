# twmr: every target creates .venv and installs the project into it when it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
CONFIG ?= experiments/thesis.toml
OUT    ?= results
N_JOBS ?= 2

.PHONY: help install test test-all lint simulate tune report bench clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*##' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-10s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)  ## create .venv and install the project

lint: $(STAMP)  ## ruff check
	$(BIN)/ruff check .

test: $(STAMP)  ## ruff + the fast test suite (slow tests deselected)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)  ## every test, the slow ones included
	$(BIN)/python -m pytest -q

simulate: $(STAMP)  ## one default AFSMC run (eight, q0 = 1 2 pi/2) -> results/simulate.parquet
	$(BIN)/twmr simulate --controller afsmc --trajectory eight --q0 1 2 1.5707963267948966 \
		--T 5 --out $(OUT)/simulate.parquet

tune: $(STAMP)  ## the thesis GA batch (AFSMC + SMC, 30 x 30, 5 seeds) -> results/
	$(BIN)/twmr tune --config $(CONFIG) --out $(OUT) --n-jobs $(N_JOBS)

report: $(STAMP)  ## tables and figures from results/ -> report/
	$(BIN)/twmr report --results $(OUT) --out report --config $(CONFIG) --n-jobs $(N_JOBS)

bench: $(STAMP)  ## performance benchmark -> results/bench/bench.parquet
	$(BIN)/twmr bench --out $(OUT)/bench

clean:  ## remove the venv and caches (keeps results/)
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
