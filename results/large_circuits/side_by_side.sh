#!/usr/bin/env bash
# Issue 36's side-by-side, one quiet window: benches/compare/large_tools.py at 16 and 20
# qubits (every tool), 24 (qsac, qsac f32, Aer, qsim: Lightning's and qulacs' gradients take
# a minute or more a call there) and 26 (qsac f32 and qsim), both circuits, 1 and 2 threads,
# then numpy's stream copy at the 20-, 24- and 26-qubit f32 state sizes (the bandwidth floor).
# Pauses the campaign runner (its pid in RUNNER_PID or /work/runner.pid) while it runs.
# Writes into OUT: side_by_side_16_20.json/.md, side_by_side_24.json/.md,
# side_by_side_26.json/.md, stream.jsonl.
# Usage: OUT=results/large_circuits/<date> PY=/path/to/venv/bin/python results/large_circuits/side_by_side.sh
set -euo pipefail
OUT=${OUT:?the folder to write into}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
mkdir -p "$OUT"
rp=${RUNNER_PID:-$(cat /work/runner.pid 2>/dev/null || true)}
if [ -n "$rp" ]; then kill -STOP "$rp"; trap 'kill -CONT "$rp"' EXIT; fi
common=(--no-shift --omp-wait-policy passive --qsac "$NEW" --timeout 1800)
"$PY" benches/compare/large_tools.py --qubits 16,20 --circuits reup,random "${common[@]}" \
  --out "$OUT/side_by_side_16_20.json" | tee "$OUT/side_by_side_16_20.md"
"$PY" benches/compare/large_tools.py --qubits 24 --circuits reup,random "${common[@]}" \
  --tools qsac,qsac-f32,aer,qsim --repeats-large 3 \
  --out "$OUT/side_by_side_24.json" | tee "$OUT/side_by_side_24.md"
"$PY" benches/compare/large_tools.py --qubits 26 --circuits reup,random "${common[@]}" \
  --tools qsac-f32,qsim --repeats-large 3 \
  --out "$OUT/side_by_side_26.json" | tee "$OUT/side_by_side_26.md"
"$PY" results/large_circuits/stream_copy.py 20,24,26 float32 > "$OUT/stream.jsonl"
