# Two commands for a new user: `make demo` and `make test`. Everything else is reachable from here too.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# Two OpenMP threads: the fastest on an idle 2-core machine. On a busy one, two threads spin against the other
# work and training gets several times slower: run `OMP_NUM_THREADS=1 make ...` there (README, Set-up).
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

# The suite in two pytest-xdist workers of one thread each, a test file per worker at a time (module fixtures
# are built once): 107 s against 152 s for one process of two threads on a 2-core AMD EPYC (735 tests).
# TEST_WORKERS=0 runs it in one process.
TEST_WORKERS ?= 2
test: setup gl
	OMP_NUM_THREADS=1 $(PY) -m pytest -q $(if $(filter-out 0,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile)

# One table at the end, all figures in out/bench.json (docs/scale.md); the long scale ladder:
# make bench BENCH_SCALE_POSES=10,100,1000
# The peers of bench_peers (YOLO11n-seg; torchvision's Mask R-CNN is already there) come with the bench extra and
# ultralytics without its dependencies (pyproject.toml says why), installed once.
ULTRALYTICS ?= ultralytics==8.4.190
$(VENV)/.bench-installed: pyproject.toml | $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]' && $(PY) -m pip install --quiet --no-deps '$(ULTRALYTICS)'
	@touch $@

bench: setup gl $(VENV)/.bench-installed
	$(PY) -m benchmarks

# The four test sets D1-D4 at 480 px, 50 images each (monitorgen testsets; docs/testsets.md). A file target:
# `make eval` depends on $(TESTSETS_DIR)/testsets.json, written once every requested set is complete.
TESTSETS_DIR ?= out/testsets
TESTSETS_ARGS ?=

.PHONY: testsets
testsets: $(TESTSETS_DIR)/testsets.json

$(TESTSETS_DIR)/testsets.json: | $(STAMP)
	@bash tools/setup_gl.sh
	$(VENV)/bin/monitorgen testsets --out $(TESTSETS_DIR) $(TESTSETS_ARGS)

# `make train`: the embedded default end to end on the CPU (docs/training.md): its own capture (40 poses x 4 textures,
# 480 px) and auto-labelled dataset, then `monitorgen train --config configs/default.toml`; leaves $(TRAIN_CHECKPOINT)
# and $(TRAIN_RUN)/val_scores.json (written when training ends). File targets: a second `make train` reuses them; a
# killed one resumes where it stopped (capture, mask and training each resume). `make train-simulator-labels`: the
# same capture and config on the simulator's exact labels ($(TRAIN_DIR)/run_simulator), the price of auto-labels.
TRAIN_DIR ?= out/train
TRAIN_RUN ?= $(TRAIN_DIR)/run
TRAIN_CHECKPOINT ?= $(TRAIN_RUN)/checkpoint_best.pt
TRAIN_CONFIG ?= configs/default.toml
TRAIN_CAPTURE_ARGS ?= --poses 40 --textures 4 --size 480 --seed 0
TRAIN_ARGS ?=
# The capture's arguments as a file target: it changes only when they do, and a capture made with other
# arguments (an earlier default, another TRAIN_CAPTURE_ARGS) is made anew, with its dataset and run after it.
TRAIN_CAPTURE_STAMP := $(TRAIN_DIR)/capture.args

.PHONY: train train-simulator-labels
train: $(TRAIN_RUN)/val_scores.json
train-simulator-labels: $(TRAIN_DIR)/run_simulator/val_scores.json

.PHONY: FORCE
$(TRAIN_CAPTURE_STAMP): FORCE
	@mkdir -p $(TRAIN_DIR)
	@echo '$(TRAIN_CAPTURE_ARGS)' | cmp -s - $@ || echo '$(TRAIN_CAPTURE_ARGS)' > $@

$(TRAIN_DIR)/capture.done: $(TRAIN_CAPTURE_STAMP) | $(STAMP)
	@bash tools/setup_gl.sh
	@if [ -d $(TRAIN_DIR)/capture ]; then echo "capture arguments changed: capturing $(TRAIN_DIR) anew"; \
		rm -rf $(TRAIN_DIR)/capture $(TRAIN_DIR)/dataset $(TRAIN_DIR)/dataset_simulator; fi
	$(VENV)/bin/monitorgen capture --out $(TRAIN_DIR)/capture $(TRAIN_CAPTURE_ARGS)
	@touch $@

$(TRAIN_DIR)/dataset/dataset.json: $(TRAIN_DIR)/capture.done
	$(VENV)/bin/monitorgen mask $(TRAIN_DIR)/capture --out $(TRAIN_DIR)/dataset

$(TRAIN_DIR)/dataset_simulator/dataset.json: $(TRAIN_DIR)/capture.done
	$(VENV)/bin/monitorgen mask $(TRAIN_DIR)/capture --out $(TRAIN_DIR)/dataset_simulator --labels simulator --no-quality

# A finished run whose inputs changed trains anew; an unfinished one (no val_scores.json yet) resumes.
$(TRAIN_RUN)/val_scores.json: $(TRAIN_DIR)/dataset/dataset.json $(TRAIN_CONFIG)
	@if [ -f $@ ]; then echo "inputs changed since $@: training anew"; rm -rf $(TRAIN_RUN); fi
	$(VENV)/bin/monitorgen train --dataset $(TRAIN_DIR)/dataset --out $(TRAIN_RUN) --config $(TRAIN_CONFIG) --resume $(TRAIN_ARGS)

$(TRAIN_DIR)/run_simulator/val_scores.json: $(TRAIN_DIR)/dataset_simulator/dataset.json $(TRAIN_CONFIG)
	@if [ -f $@ ]; then echo "inputs changed since $@: training anew"; rm -rf $(TRAIN_DIR)/run_simulator; fi
	$(VENV)/bin/monitorgen train --dataset $(TRAIN_DIR)/dataset_simulator --out $(TRAIN_DIR)/run_simulator \
		--config $(TRAIN_CONFIG) --resume $(TRAIN_ARGS)

# `make eval`: make train's checkpoint scored on D1-D4 with PartPQ/PQ for M_B, M_C, M_T, M_P (monitorgen evaluate;
# docs/evaluation.md); writes $(EVAL_DIR)/results.json, results.md (printed), figure7_<set>.jpg. Builds the test sets
# when missing, and runs `make train` when its checkpoint is missing. Re-running reuses the stored predictions.
EVAL_DIR ?= out/eval
EVAL_ARGS ?=

.PHONY: eval
eval: $(TESTSETS_DIR)/testsets.json | $(STAMP)
	@test -f $(TRAIN_CHECKPOINT) || $(MAKE) train
	$(VENV)/bin/monitorgen evaluate --checkpoint $(TRAIN_CHECKPOINT) --testset $(TESTSETS_DIR) --out $(EVAL_DIR) $(EVAL_ARGS)

# `make example`: the worked example (examples/objects/README.md) end to end, its own object set from files: the
# whole of examples/objects/run_example.sh (capture 40 poses x 4 textures at 480 px, mask with the set's part spec,
# the CPU default training, the test sets D1-D4 with the set's unseen variants, evaluate with --official), one stage
# per file target under $(EXAMPLE_DIR): a second `make example` reuses them, a killed one resumes where it stopped
# (every stage resumes). Leaves $(EXAMPLE_DIR)/eval/results.md (printed) and results.json.
EXAMPLE_DIR ?= out/example
EXAMPLE_SCRIPT := examples/objects/run_example.sh
EXAMPLE_CAPTURE_ARGS ?=
EXAMPLE_TRAIN_ARGS ?=

.PHONY: example
example: $(EXAMPLE_DIR)/eval/results.json

$(EXAMPLE_DIR)/capture.done: | $(STAMP)
	@bash tools/setup_gl.sh
	STAGES=capture CAPTURE_ARGS="$(EXAMPLE_CAPTURE_ARGS)" bash $(EXAMPLE_SCRIPT) $(EXAMPLE_DIR)
	@touch $@

$(EXAMPLE_DIR)/dataset/dataset.json: $(EXAMPLE_DIR)/capture.done
	STAGES=mask bash $(EXAMPLE_SCRIPT) $(EXAMPLE_DIR)

# As make train's: a finished run whose inputs changed trains anew; an unfinished one resumes.
$(EXAMPLE_DIR)/run/val_scores.json: $(EXAMPLE_DIR)/dataset/dataset.json configs/default.toml
	@if [ -f $@ ]; then echo "inputs changed since $@: training anew"; rm -rf $(EXAMPLE_DIR)/run; fi
	STAGES=train TRAIN_ARGS="$(EXAMPLE_TRAIN_ARGS)" bash $(EXAMPLE_SCRIPT) $(EXAMPLE_DIR)

$(EXAMPLE_DIR)/testsets/testsets.json: | $(STAMP)
	@bash tools/setup_gl.sh
	STAGES=testsets bash $(EXAMPLE_SCRIPT) $(EXAMPLE_DIR)

$(EXAMPLE_DIR)/eval/results.json: $(EXAMPLE_DIR)/run/val_scores.json $(EXAMPLE_DIR)/testsets/testsets.json
	STAGES=evaluate bash $(EXAMPLE_SCRIPT) $(EXAMPLE_DIR)

# `make grasp-demo`: in 15 clutter scenes (3-6 objects, bags of both designs overlapping) the arm picks every
# transfusion bag by its lug, opposite the seal the network finds, the depth from the simulated RGB-D sensor; the
# network and the oracle side by side, both with the sensor's depth (monitorgen grasp; docs/grasp.md; the clean
# depth's run too: GRASP_ARGS="--depth both"; the single-bag quick check: GRASP_ARGS="--scene single"); writes
# $(GRASP_DIR)/grasp_report.json (the table and the failures by cause are printed), per-scene pictures and
# grasp_demo.gif (the first clutter scene, whole). Runs `make train` when its checkpoint is missing; re-running
# resumes (a kill loses at most the scene in flight). One thread: the network's
# inference takes 0.3 s an image so, and 2-12 s with 2 threads on the shared 2 cores (measured, docs/grasp.md).
GRASP_DIR ?= out/grasp
GRASP_ARGS ?=

.PHONY: grasp-demo
grasp-demo: | $(STAMP)
	@bash tools/setup_gl.sh
	@test -f $(TRAIN_CHECKPOINT) || $(MAKE) train
	OMP_NUM_THREADS=1 $(VENV)/bin/monitorgen grasp --checkpoint $(TRAIN_CHECKPOINT) --no-train --out $(GRASP_DIR) $(GRASP_ARGS)

clean:
	rm -rf out build *.egg-info .pytest_cache
