#!/usr/bin/env python3
"""Side-by-side timing of a noisy re-uploading circuit: qsac's density-matrix backend against
PennyLane's default.mixed, in one run.

Circuit: ``qsac_circuits::templates::reuploading(n, L)`` (see circuits_tools.py) with
``depolarizing(p)`` after every one-qubit gate and ``depolarizing2(p)`` after every CNOT
(qsac: ``--noise depolarizing=p,depolarizing2=p``; PennyLane: ``DepolarizingChannel`` and a
``QubitChannel`` with the 16 Kraus operators of the two-qubit depolarizing channel, since
PennyLane has no built-in one). Readout ``<Z_q>`` on every qubit, complex128 / f64.
Timed: ``forward_ms`` (batched ``<Z_q>``) and ``gradient_ms`` (value and gradient of
``sum_b sum_q <Z_q>_b`` with respect to every angle and every input), medians of
``--repeats`` runs after a warm-up (which includes jax's compile, reported apart), one thread.

PennyLane's gradient on default.mixed is backprop (its only exact method there besides
parameter shift, which costs 2 circuit runs per angle); we time it with jax (jit) and with
autograd and report both.

Needs: numpy, pennylane, jax (the venv of circuits_tools.py); qiskit and qiskit-aer for `aer`.
Run:  cargo build --release --bin qsac
      python3 benches/compare/noise_default_mixed.py --qubits 8 --layers 5 --batch 32
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import argparse
import itertools
import json
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from circuits_tools import data, median_ms, ring  # noqa: E402


def depolarizing2_kraus(p):
    one = [np.eye(2), np.array([[0, 1], [1, 0]]), np.array([[0, -1j], [1j, 0]]),
           np.array([[1, 0], [0, -1]])]
    ks = [np.sqrt(1 - p) * np.eye(4, dtype=complex)]
    for a, b in itertools.product(range(4), range(4)):
        if a + b:
            ks.append(np.sqrt(p / 15) * np.kron(one[a], one[b]).astype(complex))
    return ks


def noisy_circuit(qml, n, layers, p):
    k2 = depolarizing2_kraus(p)

    def body(theta, x):
        k = 0
        for l in range(layers):
            last = l == layers - 1
            for q in range(n):
                qml.RX(x[..., q], wires=q)
                qml.DepolarizingChannel(p, wires=q)
            for q in range(n):
                for g in ((qml.RY, qml.RZ) if last else (qml.RX, qml.RY, qml.RZ)):
                    g(theta[k], wires=q)
                    qml.DepolarizingChannel(p, wires=q)
                    k += 1
            for a, b in ring(n):
                qml.CNOT(wires=[a, b])
                qml.QubitChannel(k2, wires=[a, b])
        return [qml.expval(qml.PauliZ(q)) for q in range(n)]

    return body


def bench_pl_jax(n, layers, batch, p, repeats):
    import jax
    import jax.numpy as jnp
    import pennylane as qml

    jax.config.update("jax_enable_x64", True)
    dev = qml.device("default.mixed", wires=n)
    qn = qml.QNode(noisy_circuit(qml, n, layers, p), dev, interface="jax",
                   diff_method="backprop")
    batched = lambda th, xs: jnp.stack(qn(th, xs))  # parameter broadcasting over xs
    fwd = jax.jit(batched)
    vg = jax.jit(jax.value_and_grad(lambda th, xs: jnp.sum(batched(th, xs)), argnums=(0, 1)))
    th, xs = (jnp.asarray(a, jnp.float64) for a in data(n, layers, batch))
    t = time.perf_counter()
    jax.block_until_ready(vg(th, xs))
    compile_s = time.perf_counter() - t
    f = median_ms(lambda: fwd(th, xs).block_until_ready(), repeats)
    g = median_ms(lambda: jax.block_until_ready(vg(th, xs)), repeats)
    z = np.asarray(fwd(th, xs)).T  # batch x n
    return f, g, {"first_gradient_call_s": round(compile_s, 1)}, z


def bench_pl_autograd(n, layers, batch, p, repeats):
    import pennylane as qml
    from pennylane import numpy as pnp

    dev = qml.device("default.mixed", wires=n)
    qn = qml.QNode(noisy_circuit(qml, n, layers, p), dev, interface="autograd",
                   diff_method="backprop")
    th0, xs0 = data(n, layers, batch)
    th = pnp.array(th0, requires_grad=True)
    xs = pnp.array(xs0, requires_grad=True)
    loss = lambda a, b: pnp.sum(pnp.stack(qn(a, b)))
    grad = qml.grad(loss, argnums=[0, 1])
    if repeats == 1:
        # One call each, no warm-up (autograd compiles nothing): at batch 32 one gradient
        # takes tens of minutes here.
        f = once_ms(lambda: qn(th, xs))
        g = once_ms(lambda: (loss(th, xs), grad(th, xs)))
    else:
        f = median_ms(lambda: qn(th, xs), repeats)
        g = median_ms(lambda: (loss(th, xs), grad(th, xs)), repeats)
    return f, g, {}, None


AER_GRADIENT_MAX_BATCH = 4


def once_ms(f):
    t = time.perf_counter()
    f()
    return (time.perf_counter() - t) * 1e3


def bench_aer(n, layers, batch, p, repeats, gradient_max_batch=AER_GRADIENT_MAX_BATCH):
    """Qiskit Aer's density-matrix method, one thread. The per-sample inputs are bound as
    parameter sets of one run (Aer's batching); Aer has no reverse mode through noise, so the
    gradient is parameter shift: every occurrence of an angle (each input is uploaded in every
    layer) is its own circuit parameter, shifted by +-pi/2, and all shifted circuits of all
    samples run as one batch of parameter sets."""
    from qiskit import QuantumCircuit, transpile
    from qiskit.circuit import ParameterVector
    from qiskit.quantum_info import SparsePauliOp
    from qiskit_aer import AerSimulator
    from qiskit_aer.noise import depolarizing_error

    # Aer's depolarizing_error(lam) is (1 - lam) rho + lam I/d: lam = 4p/3 (one qubit) and
    # 16p/15 (two qubits) give X/Y/Z each p/3 and the 15 Paulis each p/15.
    e1 = depolarizing_error(4 * p / 3, 1).to_instruction()
    e2 = depolarizing_error(16 * p / 15, 2).to_instruction()
    n_theta = 3 * n * (layers - 1) + 2 * n
    th = ParameterVector("t", n_theta)
    xs = ParameterVector("x", layers * n)  # x[l * n + q]: input q uploaded in layer l
    qc = QuantumCircuit(n)
    k = 0
    for l in range(layers):
        last = l == layers - 1
        for q in range(n):
            qc.rx(xs[l * n + q], q)
            qc.append(e1, [q])
        for q in range(n):
            for g in ((qc.ry, qc.rz) if last else (qc.rx, qc.ry, qc.rz)):
                g(th[k], q)
                qc.append(e1, [q])
                k += 1
        for a, b in ring(n):
            qc.cx(a, b)
            qc.append(e2, [a, b])
    for q in range(n):
        qc.save_expectation_value(SparsePauliOp.from_sparse_list([("Z", [q], 1.0)], n), [*range(n)],
                                  label=f"z{q}")
    sim = AerSimulator(method="density_matrix", max_parallel_threads=1,
                       max_parallel_experiments=1, max_parallel_shots=1, fusion_enable=True)
    tqc = transpile(qc, sim, optimization_level=0)
    theta0, x0 = data(n, layers, batch)
    params = list(th) + list(xs)

    def binds(rows):
        rows = np.asarray(rows)
        return [{prm: rows[:, j].tolist() for j, prm in enumerate(params)}]

    base = np.array([np.concatenate([theta0, np.tile(x0[b], layers)]) for b in range(batch)])

    def z_of(rows):
        res = sim.run(tqc, parameter_binds=binds(rows)).result()
        return np.array([[res.data(i)[f"z{q}"] for q in range(n)] for i in range(len(rows))])

    def forward():
        return z_of(base)

    n_par = len(params)
    shifted = []
    for b in range(batch):
        for j in range(n_par):
            for s in (np.pi / 2, -np.pi / 2):
                r = base[b].copy()
                r[j] += s
                shifted.append(r)
    shifted = np.array(shifted)

    def gradient():
        z = z_of(shifted).sum(axis=1).reshape(batch, n_par, 2)
        d = 0.5 * (z[..., 0] - z[..., 1])
        d_theta = d[:, :n_theta].sum(axis=0)
        d_x = d[:, n_theta:].reshape(batch, layers, n).sum(axis=1)
        return forward().sum(), d_theta, d_x

    f = median_ms(forward, repeats)
    extra = {"gradient": "parameter shift", "circuits_per_gradient": len(shifted) + batch}
    if batch > gradient_max_batch:
        # 2 x 152 shifted circuits per sample at 8 x 5: tens of minutes at batch 32 here.
        extra["gradient_skipped"] = f"batch > {gradient_max_batch}"
        return f, float("nan"), extra, forward()
    if repeats == 1:
        # One timed call, no warm-up (the forward calls above warmed the simulator): at batch
        # 32 one gradient is 9760 circuits.
        g = once_ms(gradient)
    else:
        g = median_ms(gradient, min(repeats, 3))
    return f, g, extra, forward()


def bench_qsac(n, layers, batch, p, repeats, exe):
    out = subprocess.run(
        [exe, "bench", "gradients", "--qubits", str(n), "--layers", str(layers),
         "--batch", str(batch), "--method", "adjoint", "--precision", "f64",
         "--noise", f"depolarizing={p},depolarizing2={p}",
         "--repeats", str(repeats), "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    r = json.loads(out)
    return r["forward_ms"], r["gradient_ms"], {"channels": r["channels"]}, None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--qubits", type=int, default=8)
    ap.add_argument("--layers", type=int, default=5)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--p", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tools", default="qsac,pl_jax,pl_autograd,aer")
    ap.add_argument("--qsac", default="target/release/qsac")
    ap.add_argument("--aer-gradient-max-batch", type=int, default=AER_GRADIENT_MAX_BATCH,
                    help="above this batch Aer's parameter-shift gradient is skipped")
    a = ap.parse_args()
    tools = {
        "qsac": ("qsac density backend (checkpointed reverse mode)",
                 lambda: bench_qsac(a.qubits, a.layers, a.batch, a.p, a.repeats, a.qsac)),
        "pl_jax": ("pennylane default.mixed (jax jit backprop)",
                   lambda: bench_pl_jax(a.qubits, a.layers, a.batch, a.p, a.repeats)),
        "pl_autograd": ("pennylane default.mixed (autograd backprop)",
                        lambda: bench_pl_autograd(a.qubits, a.layers, a.batch, a.p, a.repeats)),
        "aer": ("qiskit-aer density_matrix (parameter shift)",
                lambda: bench_aer(a.qubits, a.layers, a.batch, a.p, a.repeats,
                                  a.aer_gradient_max_batch)),
    }
    rows = []
    z_ref = None  # the first tool's <Z_q> (batch x n): the others must agree with it
    for name in a.tools.split(","):
        label, run = tools[name]
        f, g, extra, z = run()
        if z is not None:
            if z_ref is None:
                z_ref = (name, np.asarray(z))
            else:
                extra["max_abs_z_diff_vs_" + z_ref[0]] = float(np.max(np.abs(z - z_ref[1])))
        rows.append({"tool": name, "label": label, "forward_ms": round(f, 2),
                     "gradient_ms": None if np.isnan(g) else round(g, 2), **extra})
        print(json.dumps(rows[-1]), file=sys.stderr)
    base = next((r for r in rows if r["tool"] == "qsac"), None)
    if base:
        for r in rows:
            r["forward_vs_qsac"] = round(r["forward_ms"] / base["forward_ms"], 2)
            if r["gradient_ms"] is not None:
                r["gradient_vs_qsac"] = round(r["gradient_ms"] / base["gradient_ms"], 2)
    print(json.dumps({"qubits": a.qubits, "layers": a.layers, "batch": a.batch, "p": a.p,
                      "repeats": a.repeats, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
