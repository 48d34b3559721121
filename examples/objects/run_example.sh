#!/usr/bin/env bash
# The worked example's whole chain as a user runs it (examples/objects/README.md): capture with the clinic set,
# auto-label with its part spec (the quality table against the simulator is printed), train the CPU default,
# render its test sets D1-D4 (the unseen variants are the file's split = "test" models), and score the network
# with PartPQ per class (Table 1's layout), our metric beside the Panoptic Parts toolkit's (--official).
# Every stage resumes when re-run. Usage: examples/objects/run_example.sh [OUT] (default out/example);
# STAGES="capture mask train testsets evaluate" picks stages; CAPTURE_ARGS, TRAIN_ARGS, TESTSETS_ARGS and
# EVALUATE_ARGS add arguments (a later option wins over the same one before it)
# (e.g. TRAIN_ARGS="--set epochs=4"); TRAIN_TIMEOUT=SECONDS stops training then (its best checkpoint so far is
# what evaluate scores); on a shared machine prefix tools/heavy.sh.
set -euo pipefail
OUT=${1:-out/example}
STAGES=${STAGES:-capture mask train testsets evaluate}
HERE=$(cd "$(dirname "$0")" && pwd)
MG=${MG:-.venv/bin/monitorgen}
export MUJOCO_GL=${MUJOCO_GL:-egl}
for stage in $STAGES; do
  case $stage in
    capture) $MG capture --out "$OUT/capture" --objects "$HERE/clinic.toml" --poses 40 --textures 4 --size 480 --seed 0 ${CAPTURE_ARGS:-} ;;
    mask) $MG mask "$OUT/capture" --out "$OUT/dataset" --parts "$HERE/clinic_parts.toml" ;;
    train) timeout "${TRAIN_TIMEOUT:-0}" $MG train --dataset "$OUT/dataset" --out "$OUT/run" --config configs/default.toml \
             --resume ${TRAIN_ARGS:-} || [ $? -eq 124 ] ;;
    testsets) $MG testsets --out "$OUT/testsets" --objects "$HERE/clinic.toml" --images 30 --size 480 --seed 0 ${TESTSETS_ARGS:-} ;;
    evaluate) $MG evaluate --testset "$OUT/testsets" --out "$OUT/eval" --checkpoint "$OUT/run/checkpoint_best.pt" --official ${EVALUATE_ARGS:-} ;;
    *) echo "unknown stage $stage" >&2; exit 2 ;;
  esac
done
