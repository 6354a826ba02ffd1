#!/usr/bin/env bash
# Interleaved timings: for each line of ARGS (arguments of `qsac bench gradients`), ROUNDS
# rounds of every binary in BINS (space-separated), one line per run, so that a noisy machine
# slows every binary alike. Pauses the campaign runner (its pid in RUNNER_PID or
# /work/runner.pid) meanwhile. Medians: python3 results/large_circuits/ab_medians.py LOG.
# Usage: BINS="OLD NEW" ARGS=args.txt ROUNDS=5 results/large_circuits/ab.sh > LOG
# No pipefail: `head -1` closes the pipe on the bench, which is what it should do.
set -eu
BINS=${BINS:?binaries to time, space-separated}
ARGS=${ARGS:?a file of qsac bench gradients argument lines}
ROUNDS=${ROUNDS:-3}
rp=${RUNNER_PID:-$(cat /work/runner.pid 2>/dev/null || true)}
if [ -n "$rp" ]; then kill -STOP "$rp"; trap 'kill -CONT "$rp"' EXIT; fi
while IFS= read -r args; do
  [ -z "$args" ] && continue
  for r in $(seq "$ROUNDS"); do
    for bin in $BINS; do
      # shellcheck disable=SC2086 # the line is the bench's arguments
      line=$("$bin" bench gradients $args 2>&1 | head -1 |
        sed -E 's/ on [0-9]+ qubits//; s/ \([0-9]+ params\)//; s/forward\+gradient \(adjoint\)/f+g/')
      th=""
      case "$args" in *--threads*) th=" t2" ;; esac
      echo "$(basename "$bin") r$r$th $line"
    done
  done
done <"$ARGS"
