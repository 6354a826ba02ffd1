#!/usr/bin/env bash
# Issue 36: the 20-qubit cells, where the machine's speed drifted by a third within minutes
# during quiet_run_2026-12-24-low-cores.sh: 3 rounds, each qsac f32 before (OLD), qsac f32
# after (NEW) and qsim, one after the other, so each round's ratios come from one window.
# Writes $OUT/rounds_20_<round>_<tag>.json (OUT: results/large_circuits/2026-12-24-low-cores
# unless set; the later runs of that day set it to their own folder).
# Usage: OLD=/path/to/qsac-before NEW=/path/to/qsac PY=/path/to/venv/bin/python results/large_circuits/rounds_20_2026-12-24.sh
set -euo pipefail
OLD=${OLD:?the qsac binary from before}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
out=${OUT:-results/large_circuits/2026-12-24-low-cores}
mkdir -p "$out"
common=(--qubits 20 --circuits reup,random --no-shift --omp-wait-policy passive --timeout 600 --repeats 9)
for round in 1 2 3; do
  "$PY" benches/compare/large_tools.py --tools qsac-f32 --qsac "$OLD" "${common[@]}" --out $out/rounds_20_${round}_OLD.json
  "$PY" benches/compare/large_tools.py --tools qsac-f32 --qsac "$NEW" "${common[@]}" --out $out/rounds_20_${round}_NEW.json
  "$PY" benches/compare/large_tools.py --tools qsim --qsac "$NEW" "${common[@]}" --out $out/rounds_20_${round}_qsim.json
done
