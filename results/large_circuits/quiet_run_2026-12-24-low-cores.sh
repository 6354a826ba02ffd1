#!/usr/bin/env bash
# Issue 36, the low cores (commit b253fe5: tile bits 0-2 in place, AVX2 forms, low-control CNOT
# blends), measured in one quiet window on 2026-12-24 (AMD EPYC with AVX-512, 2 vCPU; the
# campaign runner stopped with kill -STOP). Writes into results/large_circuits/2026-12-24-low-cores/:
#   paper_sizes.jsonl        6x5 and 8x20, batch 256 through the tape and batch 1 adjoint, 1 and
#                            2 threads: the binary before (OLD, 120f584) against this one,
#                            interleaved, 3 rounds;
#   before_after_f32_{OLD,NEW}.json/.md  qsac f32 alone, OLD then NEW, 16, 20, 24, 26 qubits;
#   qsim_16_24.json, qsim_26.json  qsac (complex128 reference) and qsac f32 (NEW) against qsim
#                              (complex64), 16, 20, 24, 26 qubits (26: f32 only).
# Lightning, qulacs and Aer are not rerun: they trailed qsac in every cell of the earlier run
# (2026-12-24/), and qsac only got faster.
# Usage: OLD=/path/to/qsac-before PY=/path/to/venv/bin/python results/large_circuits/quiet_run_2026-12-24-low-cores.sh
set -euo pipefail
OLD=${OLD:?the qsac binary from before}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
out=results/large_circuits/2026-12-24-low-cores
mkdir -p $out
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
common=(--no-shift --omp-wait-policy passive --timeout 1800 --circuits reup,random --repeats 5 --repeats-large 3)
for tag in OLD NEW; do
  exe=$([ $tag = OLD ] && echo "$OLD" || echo "$NEW")
  "$PY" benches/compare/large_tools.py --qubits 16,20,24,26 --tools qsac-f32 --qsac "$exe" "${common[@]}" \
    --out $out/before_after_f32_$tag.json | tee $out/before_after_f32_$tag.md
done
"$PY" benches/compare/large_tools.py --qubits 16,20,24 --tools qsac,qsac-f32,qsim --qsac "$NEW" "${common[@]}" \
  --out $out/qsim_16_24.json | tee $out/qsim_16_24.md
"$PY" benches/compare/large_tools.py --qubits 26 --tools qsac-f32,qsim --qsac "$NEW" "${common[@]}" \
  --out $out/qsim_26.json | tee $out/qsim_26.md
