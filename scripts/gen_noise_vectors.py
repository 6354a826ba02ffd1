"""Generate the committed noisy-circuit test vectors for qsac-circuits' density-matrix backend.

Random circuits over every gate of the set with a random noise channel after most gates
(every channel of qsac's table appears in every file), in the `qsac circuit` JSON file format,
simulated by PennyLane's default.mixed in float64: the final density matrix (row-major, wire 0
= most significant bit, PennyLane's order, the same as qsac's), <Z_q> for every wire, the
observable's expectation and its gradient w.r.t. `params` (autograd backprop through the
mixed-state simulation).

Channel conventions (the ones qsac documents in circuits/src/channel.rs):
  depolarizing(p)        qml.DepolarizingChannel(p)      X, Y, Z each with p/3
  depolarizing2(p)       qml.QubitChannel: sqrt(1-p) I, sqrt(p/15) P_a (x) P_b for the 15
                         non-identity Paulis (Cirq's depolarize(p, n_qubits=2); PennyLane has
                         no two-qubit depolarizing channel)
  amplitude_damping(g)   qml.AmplitudeDamping(g)
  phase_damping(g)       qml.PhaseDamping(g)
  bit_flip(p)            qml.BitFlip(p)
  phase_flip(p)          qml.PhaseFlip(p)
  readout_error(p01,p10) qml.QubitChannel: "measure in Z, flip the bit":
                         sqrt(1-p01)|0><0|, sqrt(p01)|1><0|, sqrt(1-p10)|1><1|, sqrt(p10)|0><1|

Needs: pip install pennylane numpy   (tested with pennylane 0.45.1)
Run from the repository root:
    python3 scripts/gen_noise_vectors.py > circuits/tests/data/noise_vectors.json
"""

import itertools
import json
import os
import sys

import numpy as onp
import pennylane as qml
from pennylane import numpy as pnp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gen_pennylane_vectors import GATES, observable, random_case  # noqa: E402

I2 = onp.eye(2)
PX = onp.array([[0, 1], [1, 0]], dtype=complex)
PY = onp.array([[0, -1j], [1j, 0]], dtype=complex)
PZ = onp.array([[1, 0], [0, -1]], dtype=complex)


def depolarizing2_kraus(p):
    paulis = [I2, PX, PY, PZ]
    ks = [onp.sqrt(1 - p) * onp.eye(4, dtype=complex)]
    for a, b in itertools.product(range(4), range(4)):
        if a + b > 0:
            ks.append(onp.sqrt(p / 15) * onp.kron(paulis[a], paulis[b]))
    return ks


def readout_kraus(p01, p10):
    def at(r, c, v):
        m = onp.zeros((2, 2), dtype=complex)
        m[r, c] = onp.sqrt(v)
        return m

    return [at(0, 0, 1 - p01), at(1, 0, p01), at(1, 1, 1 - p10), at(0, 1, p10)]


CHANNELS = {
    # name: (arity, parameter names, apply(params, wires))
    "depolarizing": (1, ["p"], lambda a, w: qml.DepolarizingChannel(a[0], wires=w)),
    "depolarizing2": (2, ["p"], lambda a, w: qml.QubitChannel(depolarizing2_kraus(a[0]), wires=w)),
    "amplitude_damping": (1, ["gamma"], lambda a, w: qml.AmplitudeDamping(a[0], wires=w)),
    "phase_damping": (1, ["gamma"], lambda a, w: qml.PhaseDamping(a[0], wires=w)),
    "bit_flip": (1, ["p"], lambda a, w: qml.BitFlip(a[0], wires=w)),
    "phase_flip": (1, ["p"], lambda a, w: qml.PhaseFlip(a[0], wires=w)),
    "readout_error": (1, ["p01", "p10"], lambda a, w: qml.QubitChannel(readout_kraus(*a), wires=w)),
}


def add_channels(rng, case):
    """A weak channel (parameters in [0, 0.04)) after each gate with probability 0.4, every
    usable channel at least once: strong enough to matter, weak enough to leave the values
    and gradients of order 0.1 to 1 (a maximally mixed state would make the check vacuous)."""
    n = case["qubits"]
    names = [c for c, (arity, _, _) in CHANNELS.items() if arity <= n]
    ops = []
    pending = list(names)
    rng.shuffle(pending)
    for op in case["ops"]:
        ops.append(op)
        if pending or rng.random() < 0.4:
            name = pending.pop() if pending else names[int(rng.integers(0, len(names)))]
            arity, fields, _ = CHANNELS[name]
            ch = {"channel": name,
                  "wires": [int(w) for w in rng.choice(n, size=arity, replace=False)]}
            for f in fields:
                ch[f] = float(rng.uniform(0.0, 0.04))
            ops.append(ch)
    case["ops"] = ops
    return case


def apply_ops(case, params):
    for op in case["ops"]:
        w = op["wires"]
        if "channel" in op:
            _, fields, fn = CHANNELS[op["channel"]]
            fn([op[f] for f in fields], w)
            continue
        fn, _, na = GATES[op["gate"]]
        if na == 0:
            fn(wires=w)
            continue
        if "param" in op:
            idx = op["param"] if isinstance(op["param"], list) else [op["param"]]
            angles = [params[i] for i in idx]
        else:
            angles = op["angle"] if isinstance(op["angle"], list) else [op["angle"]]
        fn(*angles, wires=w)


def evaluate(case):
    n = case["qubits"]
    dev = qml.device("default.mixed", wires=n)

    @qml.qnode(dev, diff_method="backprop")
    def density(params):
        apply_ops(case, params)
        return qml.density_matrix(wires=list(range(n)))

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
    rho = onp.asarray(density(p), dtype=complex).reshape(-1)
    grad = qml.grad(expval)(p)
    return {
        "circuit": case,
        "rho_re": [float(v) for v in rho.real],
        "rho_im": [float(v) for v in rho.imag],
        "z": [float(v) for v in zs(p)],
        "expectation": float(expval(p)),
        "gradient": [float(v) for v in grad],
    }


def main():
    rng = onp.random.default_rng(20261217)
    cases = []
    for n, n_ops, n_params in [(1, 12, 3), (2, 16, 4), (2, 24, 4), (3, 24, 5), (3, 32, 6),
                               (4, 30, 6)]:
        # A case whose gradient nearly vanishes (e.g. a readout error before an X term) checks
        # little: draw again, deterministically from the same stream.
        while True:
            case = evaluate(add_channels(rng, random_case(rng, n, n_ops, n_params)))
            if max(abs(g) for g in case["gradient"]) > 0.05:
                break
        cases.append(case)
    json.dump({"generator": "scripts/gen_noise_vectors.py",
               "pennylane": qml.__version__, "device": "default.mixed float64",
               "cases": cases}, sys.stdout, indent=None)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
