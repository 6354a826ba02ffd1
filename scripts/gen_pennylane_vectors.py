"""Generate the committed PennyLane test vectors for qsac-circuits.

Random circuits over every gate of the set (u3 = qml.U3), in the `qsac circuit` JSON file
format, simulated by PennyLane's default.qubit in float64: final statevector (wire 0 = most
significant bit, PennyLane's order, the same as qsac's), <Z_q> for every wire, the
observable's expectation and its gradient w.r.t. `params` (autograd backprop).

Needs: pip install pennylane numpy   (tested with pennylane 0.45)
Run from the repository root:
    python3 scripts/gen_pennylane_vectors.py > circuits/tests/data/pennylane_vectors.json
"""

import json
import sys

import numpy as onp
import pennylane as qml
from pennylane import numpy as pnp

GATES = {
    # name: (pennylane op, arity, number of angles)
    "id": (qml.Identity, 1, 0),
    "x": (qml.PauliX, 1, 0),
    "y": (qml.PauliY, 1, 0),
    "z": (qml.PauliZ, 1, 0),
    "h": (qml.Hadamard, 1, 0),
    "s": (qml.S, 1, 0),
    "sdg": (lambda wires: qml.adjoint(qml.S(wires=wires)), 1, 0),
    "t": (qml.T, 1, 0),
    "tdg": (lambda wires: qml.adjoint(qml.T(wires=wires)), 1, 0),
    "sx": (qml.SX, 1, 0),
    "rx": (qml.RX, 1, 1),
    "ry": (qml.RY, 1, 1),
    "rz": (qml.RZ, 1, 1),
    "p": (qml.PhaseShift, 1, 1),
    "u3": (qml.U3, 1, 3),
    "cx": (qml.CNOT, 2, 0),
    "cy": (qml.CY, 2, 0),
    "cz": (qml.CZ, 2, 0),
    "swap": (qml.SWAP, 2, 0),
    "crx": (qml.CRX, 2, 1),
    "cry": (qml.CRY, 2, 1),
    "crz": (qml.CRZ, 2, 1),
    "rxx": (qml.IsingXX, 2, 1),
    "ryy": (qml.IsingYY, 2, 1),
    "rzz": (qml.IsingZZ, 2, 1),
}
PAULI = {"X": qml.PauliX, "Y": qml.PauliY, "Z": qml.PauliZ, "I": qml.Identity}


def random_case(rng, n, n_ops, n_params):
    names = [g for g, (_, a, _) in GATES.items() if a <= n]
    # Every gate at least once when it fits, then random ones.
    order = list(names) + [names[i] for i in rng.integers(0, len(names), n_ops)]
    rng.shuffle(order)
    ops = []
    for name in order:
        _, arity, na = GATES[name]
        wires = [int(w) for w in rng.choice(n, size=arity, replace=False)]
        op = {"gate": name, "wires": wires}
        if na > 0:
            if rng.random() < 0.6:
                idx = [int(i) for i in rng.integers(0, n_params, na)]
                op["param"] = idx[0] if na == 1 else idx
            else:
                vals = [float(v) for v in rng.uniform(-3.2, 3.2, na)]
                op["angle"] = vals[0] if na == 1 else vals
        ops.append(op)
    obs = []
    for _ in range(3):
        k = int(rng.integers(1, min(n, 3) + 1))
        wires = [int(w) for w in rng.choice(n, size=k, replace=False)]
        paulis = "".join(rng.choice(list("XYZ"), size=k))
        obs.append({"coeff": float(rng.uniform(-1, 1)), "paulis": paulis, "wires": wires})
    params = [float(v) for v in rng.uniform(-3.2, 3.2, n_params)]
    return {"qubits": n, "params": params, "ops": ops, "observable": obs}


def apply_ops(case, params):
    for op in case["ops"]:
        fn, _, na = GATES[op["gate"]]
        w = op["wires"]
        if na == 0:
            fn(wires=w)
            continue
        if "param" in op:
            idx = op["param"] if isinstance(op["param"], list) else [op["param"]]
            angles = [params[i] for i in idx]
        else:
            angles = op["angle"] if isinstance(op["angle"], list) else [op["angle"]]
        fn(*angles, wires=w)


def observable(case):
    terms = []
    for t in case["observable"]:
        word = PAULI[t["paulis"][0]](t["wires"][0])
        for p, w in zip(t["paulis"][1:], t["wires"][1:]):
            word = word @ PAULI[p](w)
        terms.append(t["coeff"] * word)
    return qml.sum(*terms)


def evaluate(case):
    n = case["qubits"]
    dev = qml.device("default.qubit", wires=n)

    @qml.qnode(dev, diff_method="backprop")
    def state(params):
        apply_ops(case, params)
        return qml.state()

    @qml.qnode(dev, diff_method="backprop")
    def zs(params):
        apply_ops(case, params)
        return [qml.expval(qml.PauliZ(q)) for q in range(n)]

    obs = observable(case)

    @qml.qnode(dev, diff_method="backprop")
    def expval(params):
        apply_ops(case, params)
        return qml.expval(obs)

    p = pnp.array(case["params"], requires_grad=True)
    psi = onp.asarray(state(p), dtype=complex)
    grad = qml.grad(expval)(p)
    return {
        "circuit": case,
        "state_re": [float(v) for v in psi.real],
        "state_im": [float(v) for v in psi.imag],
        "z": [float(v) for v in zs(p)],
        "expectation": float(expval(p)),
        "gradient": [float(v) for v in grad],
    }


def main():
    rng = onp.random.default_rng(20261212)
    cases = []
    for n, n_ops, n_params in [(1, 15, 3), (2, 20, 4), (2, 30, 5), (3, 30, 6), (3, 40, 6),
                               (4, 40, 8), (4, 50, 8), (5, 50, 10), (5, 60, 10), (6, 60, 12)]:
        cases.append(evaluate(random_case(rng, n, n_ops, n_params)))
    json.dump({"generator": "scripts/gen_pennylane_vectors.py",
               "pennylane": qml.__version__, "device": "default.qubit float64",
               "cases": cases}, sys.stdout, indent=None)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
