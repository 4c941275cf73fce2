# vfapipe — every target bootstraps its own virtual environment (.venv) when it is missing or
# when pyproject.toml changed.  `make paper` runs the whole pipeline, `make test` the suite.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
CONFIG ?= configs/flying_wing.yaml
OUT    ?= results/flying_wing
DASK   ?=
# `make paper DASK=tcp://host:8786` runs every sweep of `vfa paper` on that dask.distributed scheduler
PAPER_OPTS := $(if $(DASK),--dask-scheduler $(DASK))
# one BLAS thread per process: dense eig/schur at n~2000 are ~10x slower with 2 threads on 2 cores
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all venv test test-fast test-blas paper paper-quick bench lint docs clean

all: test

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "vfapipe needs Python >= 3.11 (set PYTHON=python3.11)")'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	@$(BIN)/python -m pytest -q --durations=15; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "ERROR: pytest collected no tests" >&2; exit 1; fi; exit $$rc

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# OpenBLAS kernels this CPU can run (SkylakeX needs AVX-512; Zen is run as Haswell); the structural and ROM
# tests whose results go through dense LAPACK/BLAS (eigenproblems, Lyapunov, Schur, solves); BLAS_TESTS=... to widen
BLAS_CORES ?= Haswell Sandybridge
BLAS_TESTS ?= tests/structure/test_modes.py tests/structure/test_static.py tests/structure/test_convergence.py \
  tests/rom/test_balanced.py tests/rom/test_quadratic.py tests/rom/test_discrete.py tests/rom/test_discrete_fast.py
test-blas: $(STAMP)
	@set -e; for core in $(BLAS_CORES); do for n in 1 2; do \
	  echo "== OPENBLAS_CORETYPE=$$core, $$n BLAS thread(s)"; \
	  OPENBLAS_CORETYPE=$$core OPENBLAS_NUM_THREADS=$$n OMP_NUM_THREADS=$$n $(BIN)/python -m tests.blas_kernel $$core $$n; \
	  OPENBLAS_CORETYPE=$$core OPENBLAS_NUM_THREADS=$$n OMP_NUM_THREADS=$$n $(BIN)/python -m pytest -q -p no:cacheprovider $(BLAS_TESTS); \
	done; done

# one process (`vfa batch`): imports, compiled kernels and code versions are paid once, not per command
COUPLED := --config $(CONFIG) --out $(OUT)_coupled --set reduction.control_coupling=true
paper: $(STAMP)
	@echo '== vfa paper: every stage of $(CONFIG) in order through the cache, then REPORT.md (about 5 min on 2 cores, resumable);'
	@echo '   then seed Fig. 8 with the state-input coupling kept (reduction.control_coupling, docs/studies/rom_error_budget.md)'
	@echo '   in $(OUT)_coupled, and the clamped HALE wing: modes, flutter and divergence sweep, its own REPORT.md'
	$(BIN)/vfa batch 'paper --config $(CONFIG) --out $(OUT) $(PAPER_OPTS)' \
	  'reduce $(COUPLED)' \
	  'simulate $(COUPLED) --model rom --rom-size 15 --input da --amplitude-deg 10 --compare' \
	  'report $(COUPLED)' \
	  'paper --config configs/hale_wing.yaml --out results/hale_wing'

paper-quick: $(STAMP)
	$(BIN)/vfa paper --config configs/flying_wing_quick.yaml --out results/flying_wing_quick $(PAPER_OPTS)

bench: $(STAMP)
	$(BIN)/python benchmarks/run_benchmarks.py --out results/benchmarks.json

lint: $(STAMP)
	$(BIN)/ruff check vfapipe tests benchmarks studies

docs: $(STAMP)
	$(BIN)/python -m vfapipe.config.docs
	$(BIN)/python -c 'from vfapipe.cli import app; from vfapipe.reports.cli_reference import write_cli_docs; write_cli_docs(app)'
	@if [ -f results/flying_wing/REPORT.md ]; then $(BIN)/python -m vfapipe.reports.readme_table results/flying_wing/REPORT.md README.md; fi

clean:  # keeps the committed reference reproduction (results/flying_wing/REPORT.md and its figures)
	rm -rf results/*/ .pytest_cache
	-git checkout -- results 2>/dev/null
