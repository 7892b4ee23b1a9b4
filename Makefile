# Every target builds or refreshes .venv from the project's own files first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# numba caches each kernel keyed on its own file only: a kernel whose callee in another file
# changed would load stale code. So any change under planning/ drops the whole cache and
# compiles afresh (about 30 s), before the tests.
KERNELS := $(VENV)/.kernels
WORKERS ?= 2

.PHONY: venv kernels test lint demo bench clean

# uv (from PyPI, into the venv) installs the same packages as pip in about a third of the time
# (docs/performance.md); pip does it if uv cannot. --compile-bytecode as pip does: where
# PYTHONDONTWRITEBYTECODE is set, every process would compile its imports again (numpy alone
# took 50 % longer to import, and the tests 30 % longer).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet uv
	$(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python -e '.[dev]' \
		|| $(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

$(KERNELS): $(STAMP) $(wildcard planner_service/planning/*.py)
	find planner_service -name '*.nb[ic]' -delete
	$(BIN)/planner-service compile
	touch $(KERNELS)

kernels: $(KERNELS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# WORKERS pytest-xdist workers for everything but the tests marked serial, which then run alone
# (they bound real-time deadlines that another test's load beside them could break). Each
# xdist_group (a module's shared fixture, the float64 kernels' compile) stays on one worker.
# Two workers halve the wall time on two cores; a third gains nothing (docs/performance.md).
test: $(STAMP)
	$(MAKE) --jobs=2 lint kernels  # mypy (about 20 s) beside the kernels' compile (about 30 s)
	$(BIN)/pytest -q -n $(WORKERS) --dist loadgroup --no-loadscope-reorder -m "not serial"
	$(BIN)/pytest -q -m serial

demo: $(KERNELS)
	$(BIN)/planner-service demo

bench: $(KERNELS)
	$(BIN)/python -m bench.planner --quick

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
	find . -path ./$(VENV) -prune -o -name '*.nb[ic]' -print | xargs rm -f  # numba's kernel cache
