#!/usr/bin/env bash
# Run a CPU-heavy command (training, evaluation, renders, a test suite, a benchmark, a grasp run) in the one slot
# of this 2-core machine: waits until the slot is free, runs the command, frees the slot on exit. One slot, not
# two: two jobs of two OpenMP threads on two cores run several times slower each (a training step 3.2 s alone,
# 16.8 s beside another), so queueing them one after the other finishes both sooner.
# Usage: tools/heavy.sh COMMAND [ARGS...]     (prints the wait and the command on stderr)
set -u
if [ $# -eq 0 ]; then echo "usage: tools/heavy.sh COMMAND [ARGS...]" >&2; exit 2; fi
lock="${MONITORGEN_HEAVY_LOCK:-/tmp/monitorgen_heavy.lock}"
exec 9>"$lock"
if ! flock -n 9; then
  echo "[heavy.sh] waiting for the slot ($lock): $*" >&2
  flock 9
fi
echo "[heavy.sh] $(date +%H:%M:%S) start: $*" >&2
"$@"
rc=$?
echo "[heavy.sh] $(date +%H:%M:%S) done (exit $rc): $*" >&2
exit $rc
