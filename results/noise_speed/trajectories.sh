#!/usr/bin/env bash
# Trajectories against the density matrix as qubits grow: templates::reuploading(n, 3) with
# depolarizing(0.01) after every one-qubit gate and depolarizing2(0.01) after every CNOT,
# batch 1, f64, one thread, medians of 3. Density: forward <Z_q> and the checkpointed
# reverse-mode gradient; trajectories (100 per sample): forward and the sampled
# parameter-shift gradient. Writes results/noise_speed/trajectories.jsonl.
set -euo pipefail
QSAC=${QSAC:-target/release/qsac}
out=results/noise_speed/trajectories.jsonl
: > $out
noise=depolarizing=0.01,depolarizing2=0.01
for n in 2 4 6 8 10; do
    $QSAC bench gradients --qubits $n --layers 3 --batch 1 --precision f64 --repeats 3 \
        --noise $noise --method adjoint --json >> $out
done
for n in 2 4 6 8 10; do
    method=parameter-shift
    $QSAC bench gradients --qubits $n --layers 3 --batch 1 --precision f64 --repeats 3 \
        --noise $noise --trajectories 100 --method $method --json >> $out
done
