#!/usr/bin/env bash
# Issue 36's measurements of 2026-12-24 (AMD EPYC with AVX-512, 2 vCPU), in one quiet window
# (the campaign runner stopped with kill -STOP). Writes into results/large_circuits/2026-12-24/:
#   paper_sizes.jsonl   the paper's sizes (6x5, 8x20; batch 256 through the tape, batch 1
#                       adjoint; 1 and 2 threads), the binary from before this session's
#                       engine changes (OLD) against this one, interleaved, 3 rounds;
#   side_by_side_16_20.json/.md   every tool, 16 and 20 qubits, both circuits;
#   side_by_side_24.json/.md      24 qubits without Lightning and qulacs (their gradients take
#                                 a minute or more a call);
#   side_by_side_26.json/.md      26 qubits, qsac f32 against qsim (complex64) alone.
# Usage: OLD=/path/to/qsac-before PY=/path/to/venv/bin/python results/large_circuits/quiet_run_2026-12-24.sh
set -euo pipefail
OLD=${OLD:?the qsac binary from before}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
out=results/large_circuits/2026-12-24
: > $out/paper_sizes.jsonl
for round in 1 2 3; do
  for exe in "$OLD" "$NEW"; do
    tag=$([ "$exe" = "$OLD" ] && echo before || echo after)
    for cfg in "6 5 256 tape" "8 20 256 tape" "6 5 1 adjoint" "8 20 1 adjoint"; do
      set -- $cfg
      for threads in "" "--threads"; do
        r=$("$exe" bench gradients --qubits $1 --layers $2 --batch $3 --precision f32 \
              --method $4 $threads --repeats 9 --json)
        echo "{\"round\":$round,\"binary\":\"$tag\",\"threads\":\"$threads\",\"gradients\":$r}" >> $out/paper_sizes.jsonl
      done
    done
  done
done
common=(--no-shift --omp-wait-policy passive --qsac "$NEW" --timeout 1800)
"$PY" benches/compare/large_tools.py --qubits 16,20 --circuits reup,random "${common[@]}" \
  --out $out/side_by_side_16_20.json | tee $out/side_by_side_16_20.md
"$PY" benches/compare/large_tools.py --qubits 24 --circuits reup,random "${common[@]}" \
  --tools qsac,qsac-f32,aer,qsim --repeats-large 3 \
  --out $out/side_by_side_24.json | tee $out/side_by_side_24.md
"$PY" benches/compare/large_tools.py --qubits 26 --circuits reup,random "${common[@]}" \
  --tools qsac-f32,qsim --repeats-large 3 \
  --out $out/side_by_side_26.json | tee $out/side_by_side_26.md
