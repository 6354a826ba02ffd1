"""Check that Qiskit reads qsac's OpenQASM 2.0 export and gives the same expectations.

For every circuit of circuits/tests/data/pennylane_vectors.json (random circuits over every
gate) and the issue's example, run `qsac circuit qasm` (export, angles bound) and
`qsac circuit eval` (qsac's <Z_q> and observable), load the QASM with
qiskit.qasm2.loads, and compare <Z_q> and the observable from qiskit.quantum_info.Statevector.
Qubit indices are unambiguous in both (Qiskit's little-endian ordering only affects how a
statevector is printed), so <Z_q> compares directly.

Needs: pip install qiskit numpy   (tested with qiskit 2.6)
Run from the repository root after `cargo build`:
    python3 scripts/qiskit_check.py [path/to/qsac]
Prints one line per circuit and exits non-zero on a mismatch above 1e-10.
"""

import json
import os
import subprocess
import sys
import tempfile

from qiskit import qasm2
from qiskit.quantum_info import SparsePauliOp, Statevector

QSAC = sys.argv[1] if len(sys.argv) > 1 else "target/debug/qsac"
ISSUE = {"qubits": 3, "params": [0.1, 0.2], "ops": [
    {"gate": "h", "wires": [0]}, {"gate": "rx", "wires": [1], "param": 0},
    {"gate": "crz", "wires": [0, 2], "param": 1}, {"gate": "u3", "wires": [2], "param": [0, 1, 0]},
    {"gate": "rz", "wires": [2], "angle": 0.25}],
    "observable": [{"coeff": 1.0, "paulis": "Z", "wires": [0]},
                   {"coeff": -0.5, "paulis": "ZX", "wires": [0, 2]}]}


def qiskit_observable(circ):
    n = circ["qubits"]
    # SparsePauliOp.from_sparse_list takes (letters, qubit indices, coeff).
    terms = [(t["paulis"], t["wires"], t["coeff"]) for t in circ["observable"]]
    return SparsePauliOp.from_sparse_list(terms, num_qubits=n)


def check(circ, tmp):
    path = os.path.join(tmp, "c.json")
    with open(path, "w") as f:
        json.dump(circ, f)
    text = subprocess.run([QSAC, "circuit", "qasm", path], check=True, capture_output=True, text=True).stdout
    ours = json.loads(subprocess.run([QSAC, "circuit", "eval", path], check=True, capture_output=True, text=True).stdout)
    qc = qasm2.loads(text)
    sv = Statevector.from_instruction(qc)
    n = circ["qubits"]
    z = [sv.expectation_value(SparsePauliOp.from_sparse_list([("Z", [q], 1.0)], num_qubits=n)).real for q in range(n)]
    err = max(abs(a - b) for a, b in zip(z, ours["z"]))
    if circ.get("observable"):
        e = sv.expectation_value(qiskit_observable(circ)).real
        err = max(err, abs(e - ours["expectation"]))
    return err


def main():
    with open("circuits/tests/data/pennylane_vectors.json") as f:
        cases = [c["circuit"] for c in json.load(f)["cases"]]
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for i, circ in enumerate([ISSUE] + cases):
            err = check(circ, tmp)
            worst = max(worst, err)
            print(f"circuit {i}: {circ['qubits']} qubits, {len(circ['ops'])} ops, max |qiskit - qsac| = {err:.2e}")
    print(f"worst: {worst:.2e}")
    sys.exit(0 if worst < 1e-10 else 1)


if __name__ == "__main__":
    main()
