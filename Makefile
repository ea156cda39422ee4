# cooplift: `make demo` and `make test` set everything up on a machine with Python 3.11 and make.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out/demo
# pytest-xdist processes for `make test` (`auto`: one per CPU; 0 runs the suite in one process)
TEST_WORKERS ?= auto
# The suite's kernels are compiled by LLVM at -O1 (NUMBA_OPT=1), into a cache of their own.
# Compiling is most of a fresh suite's time (numba's compile events, logged per function over
# a cold run here: 2,367 of 3,052 worker-seconds at numba's default -O3), and -O1 takes less
# of it: the same cold suite ran in 1,347 s of pytest against 1,526 s (user CPU 41.8 against
# 48.2 min; compile events 2,016 against 2,367 s). Most of the compile time is numba's own
# typing and lowering, which the level does not change. The numbers are the same: without
# fastmath no LLVM level changes a floating-point result (the suite's bit-for-bit tests run
# at -O1 too). Users, `make demo` and `make bench` keep -O3 kernels, cached beside the sources.
TEST_NUMBA_CACHE ?= $(abspath $(VENV))/test-kernel-cache

export MPLBACKEND := Agg
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
# Python's bytecode cache on for make's commands even where the environment turns it off:
# with PYTHONDONTWRITEBYTECODE=1 every process compiled numba, SciPy and cooplift from source
# again (a warm `cooplift run paper-a-spiral --no-plots` took 2.9 s instead of 0.8 s here),
# and the suite starts hundreds of such processes.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: setup demo test lint typecheck bench docs-numbers docs-bench docs-bench-render clean

setup: $(STAMP)

# uv resolves the same packages as pip and fetches them in parallel: a fresh set-up took
# ~1.5 min with it against 6-10 min with pip here, where each download from the index waits
# seconds. pip does it all when uv cannot be installed or fails.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	{ $(BIN)/python -m pip install --quiet 'uv>=0.4' && \
	  $(BIN)/uv pip install --python $(BIN)/python --quiet --compile-bytecode -e '.[all,test]'; } || \
	{ $(BIN)/python -m pip install --quiet --upgrade pip && \
	  $(BIN)/python -m pip install --quiet -e '.[all,test]'; }
	touch $(STAMP)

demo: setup
	$(BIN)/cooplift run single-arm-line --out $(OUT)

test: setup
	$(BIN)/python -m ruff check .
	$(BIN)/python -m ruff format --check .
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m mypy
	NUMBA_OPT=1 NUMBA_CACHE_DIR=$(TEST_NUMBA_CACHE) $(BIN)/python -m pytest -q -n $(TEST_WORKERS)

lint: setup
	$(BIN)/python -m ruff check .
	$(BIN)/python -m ruff format --check .
	$(BIN)/lint-imports --no-cache

# the type checker on src/ (configuration in pyproject.toml; also run by `test`)
typecheck: setup
	$(BIN)/python -m mypy

bench: setup
	$(BIN)/python bench/run_all.py

# rerun the studies whose numbers README.md and docs/ quote (docs/numbers/*.json, about 3 min)
# and re-render the marked tables and values; tests/docs/test_numbers.py checks they agree
docs-numbers: setup
	$(BIN)/python -m cooplift_studies.docs_numbers

# run the benchmarks on a quiet machine, keep their rows as docs/numbers/bench.json and
# re-render the README's speed table from them
docs-bench: bench docs-bench-render

# the same from an out/bench/results.json made otherwise, for example joined from runs of single
# modules in the quiet spells of a shared machine (`bench/run_all.py --merge`)
docs-bench-render: setup
	$(BIN)/python -c "import json; d = json.load(open('out/bench/results.json')); \
	json.dump({k: d[k] for k in ('created', 'quick', 'seconds', 'load_start', 'load_end', \
	'machine', 'threads', 'versions', 'failed', 'rows')}, open('docs/numbers/bench.json', 'w'), indent=1)"
	$(BIN)/python -m cooplift_studies.docs_numbers --render

clean:
	rm -rf $(VENV) out build *.egg-info src/*.egg-info .pytest_cache
	find src tests bench -name __pycache__ -type d -prune -exec rm -rf {} +  # numba caches too
