#!/usr/bin/env bash
# The issue #24 measurements that need a quiet machine, in one window (stop everything else
# first: `pkill -STOP -f qsac-campaign`). Writes into results/large_circuits/:
#   batch256.jsonl   the paper's sizes at batch 256, the binary from before the #24 work
#                    (OLD) against this one, interleaved, 3 rounds: the circuits through the
#                    tape (the hybrid layers' path) and one Full QSAC SAC update;
#   stream.jsonl     numpy stream-copy bandwidth at the 20- and 24-qubit state sizes;
#   side_by_side.json + side_by_side.md   benches/compare/large_tools.py, 6-20 qubits (all
#                    tools, both circuits, the 8x20 critic and parameter shift), then 24 qubits
#                    (re-uploading only; qulacs left out: its gradient takes minutes a call);
#   side_by_side_c64.json + .md   qsac in f32 and qsim (complex64) alone, 6-24 qubits.
# The grid ran right after: cargo bench --bench circuits -- grid, then
# cargo run --release --example plot_gradient_scaling (figures to results/gradient_scaling/).
# Usage: OLD=/path/to/qsac-before PY=/path/to/venv/bin/python results/large_circuits/quiet_run.sh
set -euo pipefail
OLD=${OLD:?the qsac binary from before the amplitude layout work}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
out=results/large_circuits
: > $out/batch256.jsonl
for round in 1 2 3; do
  for exe in "$OLD" "$NEW"; do
    tag=$([ "$exe" = "$OLD" ] && echo before || echo after)
    for cfg in "6 5" "8 20"; do
      set -- $cfg
      for threads in "" "--threads"; do
        r=$("$exe" bench gradients --qubits $1 --layers $2 --batch 256 --precision f32 \
              --method tape $threads --repeats 7 --json)
        echo "{\"round\":$round,\"binary\":\"$tag\",\"gradients\":$r}" >> $out/batch256.jsonl
      done
    done
    for t in 1 2; do
      r=$("$exe" bench update --config configs/full_qsac.toml --batch 256 --threads $t \
            --repeats 9 --json)
      echo "{\"round\":$round,\"binary\":\"$tag\",\"threads\":$t,\"update\":$r}" >> $out/batch256.jsonl
    done
  done
done
"$PY" results/large_circuits/stream_copy.py 20,24 float64 > $out/stream.jsonl
"$PY" benches/compare/large_tools.py --qubits 6,8,12,16,20 --qsac "$NEW" \
  --out $out/side_by_side.json --timeout 3600 | tee $out/side_by_side.md
"$PY" benches/compare/large_tools.py --qubits 24 --circuits reup --no-shift \
  --tools qsac,aer,qsim,lightning --repeats-large 2 --qsac "$NEW" \
  --out $out/side_by_side_24.json --timeout 3600 | tee $out/side_by_side_24.md
# qsac in f32 against qsim (complex64 only), like with like, right after.
"$PY" benches/compare/large_tools.py --qubits 6,8,12,16,20,24 --circuits reup,random \
  --no-shift --tools qsac-f32,qsim --repeats-large 3 --qsac "$NEW" \
  --out $out/side_by_side_c64.json --timeout 1200 | tee $out/side_by_side_c64.md
