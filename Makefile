# Two commands for a new user: `make demo` and `make test`. Everything else is reachable from here too.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# One BLAS/OpenMP thread per process: the machine is small and shared, and renders run beside training.
export OMP_NUM_THREADS ?= 2

DEMO_DIR ?= out/demo

.PHONY: setup demo test bench clean gl

setup: $(STAMP)

gl:
	@bash tools/setup_gl.sh

$(STAMP): pyproject.toml
	@bash tools/setup_gl.sh
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: setup
	$(PY) -m monitorgen.demo --out $(DEMO_DIR)

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) -m benchmarks

clean:
	rm -rf out build *.egg-info .pytest_cache
