#!/usr/bin/env bash
# Issue 36's before/after rounds in one quiet window (stop the campaign runner first with
# kill -STOP): for each qubit count in QUBITS and each of ROUNDS rounds, qsac f32 before
# (OLD), qsac f32 after (NEW) and qsim, one after the other (benches/compare/large_tools.py,
# both circuits, 1 and 2 threads), so each round's ratios come from one window; then the
# paper's sizes unless PAPER=0 (6x5 and 8x20; batch 256 through the tape, batch 1 adjoint; 1
# and 2 threads), OLD against NEW interleaved, 3 rounds of 9 repeats. Writes into OUT:
#   rounds_<qubits>_<round>_<OLD|NEW|qsim>.json, paper_sizes.jsonl.
# Usage: OLD=/path/to/qsac-before NEW=/path/to/qsac PY=/path/to/venv/bin/python OUT=folder \
#   QUBITS="16 20 24 26" ROUNDS=3 results/large_circuits/rounds.sh
set -euo pipefail
OLD=${OLD:?the qsac binary from before}
NEW=${NEW:-target/release/qsac}
PY=${PY:-python3}
out=${OUT:?the folder to write into}
mkdir -p "$out"
for q in ${QUBITS:-20}; do
  common=(--qubits "$q" --circuits reup,random --no-shift --omp-wait-policy passive --timeout 1800
          --repeats "${REPEATS:-9}" --repeats-large 3)
  for round in $(seq "${ROUNDS:-3}"); do
    for tag in OLD NEW qsim; do
      case $tag in
        OLD) args=(--tools qsac-f32 --qsac "$OLD") ;;
        NEW) args=(--tools qsac-f32 --qsac "$NEW") ;;
        qsim) args=(--tools qsim --qsac "$NEW") ;;
      esac
      "$PY" benches/compare/large_tools.py "${args[@]}" "${common[@]}" \
        --out "$out/rounds_${q}_${round}_${tag}.json" > /dev/null
    done
  done
done
[ "${PAPER:-1}" = 0 ] && exit 0
: > "$out/paper_sizes.jsonl"
for round in 1 2 3; do
  for tag in OLD NEW; do
    exe=$([ "$tag" = OLD ] && echo "$OLD" || echo "$NEW")
    for cfg in "6 5 256 tape" "8 20 256 tape" "6 5 1 adjoint" "8 20 1 adjoint"; do
      set -- $cfg
      for threads in "" "--threads"; do
        r=$("$exe" bench gradients --qubits $1 --layers $2 --batch $3 --precision f32 \
              --method $4 $threads --repeats 9 --json)
        echo "{\"round\":$round,\"binary\":\"$tag\",\"threads\":\"$threads\",\"gradients\":$r}" >> "$out/paper_sizes.jsonl"
      done
    done
  done
done
