#!/usr/bin/env bash
# Large circuits at batch 1 (issue #24): the tiled large-state path against the binary
# before it, interleaved (old, new, old, new ...), 1 and 2 threads, f64, adjoint, medians of
# 5; a 24-qubit f32 gradient; and the stream-copy bandwidth of a 20-qubit f64 state's size.
# Usage: OLD=/path/to/qsac-before results/large_circuits/run.sh > results/large_circuits/runs.jsonl
set -euo pipefail
OLD=${OLD:?the qsac binary from before the large-state path}
NEW=${NEW:-target/release/qsac}
for round in 1 2 3; do
  for n in 16 20; do
    for threads in "" "--threads"; do
      for exe in "$OLD" "$NEW"; do
        tag=$([ "$exe" = "$OLD" ] && echo old || echo new)
        r=$("$exe" bench gradients --qubits $n --layers 5 --batch 1 --method adjoint \
              --precision f64 $threads --repeats 5 --json)
        echo "{\"round\":$round,\"binary\":\"$tag\",\"result\":$r}"
      done
    done
  done
done
for threads in "" "--threads"; do
  r=$("$NEW" bench gradients --qubits 24 --layers 5 --batch 1 --method adjoint \
        --precision f32 $threads --repeats 3 --json)
  echo "{\"round\":1,\"binary\":\"new\",\"result\":$r}"
done
${PY:-python3} - <<'PY'
import json, time
import numpy as np
n = 1 << 20                       # a 20-qubit f64 state: re and im, 8 MiB each
for label, a in (("re+im f64, 16 MiB", np.ones(2 * n)),):
    b = np.empty_like(a)
    ts = []
    for _ in range(20):
        t = time.perf_counter(); np.copyto(b, a); ts.append(time.perf_counter() - t)
    t = float(np.median(ts))
    print(json.dumps({"stream_copy": label, "median_s": t,
                      "gb_per_s": 2 * a.nbytes / t / 1e9}))
PY
