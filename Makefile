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

# `gl` runs on every demo/test/bench (a quick check): MUJOCO_GL may name another backend than at set-up.

setup: $(STAMP)

gl:
	@bash tools/setup_gl.sh

$(STAMP): pyproject.toml
	@bash tools/setup_gl.sh
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: setup gl
	$(PY) -m monitorgen.demo --out $(DEMO_DIR)

test: setup gl
	$(PY) -m pytest -q

bench: setup gl
	$(PY) -m benchmarks

clean:
	rm -rf out build *.egg-info .pytest_cache
