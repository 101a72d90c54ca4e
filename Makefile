# twmr: every target creates .venv and installs the project into it when it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
CONFIG ?= experiments/thesis.toml
OUT    ?= results
N_JOBS ?= 2
DRAWS  ?= 200

.PHONY: help install test test-all golden lint docs serve simulate tune robustness pareto report bench bench-tuners clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*##' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-12s %s\n", $$1, $$2}'

# The install ends by compiling the Numba kernels into their on-disk cache (progress shown), so
# that the first `make tune` loads them instead of compiling; WARMUP=0 skips that step.
WARMUP ?= 1
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,peers,docs]'
	@if [ "$(WARMUP)" != 0 ]; then $(BIN)/python -m twmr_core.warmup; fi
	@touch $(STAMP)

install: $(STAMP)  ## create .venv, install the project, compile the kernels into the cache

golden: $(STAMP)  ## regenerate the golden files of the tests (tests/data) after a deliberate change of the report; review their diff
	$(BIN)/python -m pytest -q tests/test_report.py -k golden --regen-golden

lint: $(STAMP)  ## ruff check
	$(BIN)/ruff check .

test: $(STAMP)  ## ruff + the fast test suite (slow tests deselected)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)  ## every test, the slow ones included
	$(BIN)/python -m pytest -q

# NO_MKDOCS_2_WARNING: Material's banner about its successor, printed on every build. No --quiet:
# it hides the warnings that --strict counts, and the build then passes with broken links.
docs: $(STAMP)  ## the documentation site from docs/ -> site/ (mkdocs build --strict)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

serve: $(STAMP)  ## the documentation site, live at http://127.0.0.1:8000 (mkdocs serve)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

simulate: $(STAMP)  ## one default AFSMC run (eight, q0 = 1 2 pi/2) -> results/simulate.parquet
	$(BIN)/twmr simulate --controller afsmc --trajectory eight --q0 1 2 1.5707963267948966 \
		--T 5 --out $(OUT)/simulate.parquet

tune: $(STAMP)  ## the thesis GA batch (AFSMC + SMC, 30 x 30, 5 seeds) -> results/
	$(BIN)/twmr tune --config $(CONFIG) --out $(OUT) --n-jobs $(N_JOBS) --force

# What the report reads; each is (re)made when missing or older than what it is made from.
$(OUT)/thesis/runs.parquet: experiments/thesis.toml | $(STAMP)
	$(BIN)/twmr tune --config experiments/thesis.toml --out $(OUT) --n-jobs $(N_JOBS) --force
$(OUT)/saturated/runs.parquet: experiments/saturated.toml | $(STAMP)
	$(BIN)/twmr tune --config experiments/saturated.toml --out $(OUT) --n-jobs $(N_JOBS) --force
$(OUT)/thesis_best/runs.parquet: experiments/thesis_best.toml | $(STAMP)
	$(BIN)/twmr tune --config experiments/thesis_best.toml --out $(OUT) --n-jobs $(N_JOBS) --force
$(OUT)/real_robot/runs.parquet: experiments/real_robot.toml | $(STAMP)
	$(BIN)/twmr tune --config experiments/real_robot.toml --out $(OUT) --n-jobs $(N_JOBS) --force
$(OUT)/real_robot_pareto/pareto.parquet: experiments/real_robot_pareto.toml | $(STAMP)
	$(BIN)/twmr tune --config experiments/real_robot_pareto.toml --out $(OUT) --n-jobs $(N_JOBS) --force
$(OUT)/%/robustness.parquet: $(OUT)/%/runs.parquet
	$(BIN)/twmr robustness --results $(OUT)/$* --draws $(DRAWS) --n-jobs $(N_JOBS)

pareto: $(OUT)/real_robot_pareto/pareto.parquet  ## the real robot's tracking-against-smoothness fronts (NSGA-II, AFSMC, SMC, Kanayama; minutes) -> results/real_robot_pareto/

robustness: $(OUT)/thesis/robustness.parquet $(OUT)/saturated/robustness.parquet $(OUT)/real_robot/robustness.parquet  ## Monte Carlo robustness of the thesis, saturated and real-robot experiments

report: $(STAMP) $(OUT)/thesis/robustness.parquet $(OUT)/saturated/robustness.parquet $(OUT)/thesis_best/runs.parquet $(OUT)/real_robot/robustness.parquet $(OUT)/real_robot_pareto/pareto.parquet  ## tables and figures -> report/ (tunes and runs robustness first if needed; shows results/tuners/ if bench-tuners made it)
	$(BIN)/twmr report --results $(OUT) --out report --config $(CONFIG) --tune --n-jobs $(N_JOBS)

bench: $(STAMP)  ## performance benchmark -> results/bench/bench.parquet
	$(BIN)/twmr bench --out $(OUT)/bench

bench-tuners: $(STAMP)  ## every built-in tuner on the thesis fitness, seeds 1-10, 900 evaluations -> results/tuners/
	$(BIN)/twmr compare-tuners --config $(CONFIG) --seeds 1..10 --out $(OUT)/tuners --n-jobs $(N_JOBS)

clean:  ## remove the venv and caches (keeps results/)
	rm -rf $(VENV) .pytest_cache .ruff_cache build site *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
