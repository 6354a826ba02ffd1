#!/usr/bin/env bash
# Side-by-side timing of the noisy 8-qubit, 5-layer re-uploading circuit (see
# benches/compare/noise_default_mixed.py): qsac's density backend, PennyLane default.mixed
# (autograd backprop) and Qiskit Aer's density_matrix method, one thread each.
# Run from the repository root with the venv that has pennylane, qiskit and qiskit-aer.
set -euo pipefail
PY=${PY:-python3}
out=results/noise_speed
cargo build --release --bin qsac
$PY benches/compare/noise_default_mixed.py --qubits 8 --layers 5 --batch 1 --repeats 3 \
    --tools qsac,pl_autograd,aer > $out/batch1.json
$PY benches/compare/noise_default_mixed.py --qubits 8 --layers 5 --batch 32 --repeats 3 \
    --tools qsac,aer > $out/batch32.json
