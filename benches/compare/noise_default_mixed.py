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

Needs: numpy, pennylane, jax (the venv of circuits_tools.py).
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
    z = np.asarray(fwd(th, xs))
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
    f = median_ms(lambda: qn(th, xs), repeats)
    g = median_ms(lambda: (loss(th, xs), grad(th, xs)), repeats)
    return f, g, {}, None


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
    ap.add_argument("--tools", default="qsac,pl_jax,pl_autograd")
    ap.add_argument("--qsac", default="target/release/qsac")
    a = ap.parse_args()
    tools = {
        "qsac": ("qsac density backend (checkpointed reverse mode)",
                 lambda: bench_qsac(a.qubits, a.layers, a.batch, a.p, a.repeats, a.qsac)),
        "pl_jax": ("pennylane default.mixed (jax jit backprop)",
                   lambda: bench_pl_jax(a.qubits, a.layers, a.batch, a.p, a.repeats)),
        "pl_autograd": ("pennylane default.mixed (autograd backprop)",
                        lambda: bench_pl_autograd(a.qubits, a.layers, a.batch, a.p, a.repeats)),
    }
    rows = []
    for name in a.tools.split(","):
        label, run = tools[name]
        f, g, extra, _ = run()
        rows.append({"tool": name, "label": label, "forward_ms": round(f, 2),
                     "gradient_ms": round(g, 2), **extra})
        print(json.dumps(rows[-1]), file=sys.stderr)
    base = next((r for r in rows if r["tool"] == "qsac"), None)
    if base:
        for r in rows:
            r["forward_vs_qsac"] = round(r["forward_ms"] / base["forward_ms"], 2)
            r["gradient_vs_qsac"] = round(r["gradient_ms"] / base["gradient_ms"], 2)
    print(json.dumps({"qubits": a.qubits, "layers": a.layers, "batch": a.batch, "p": a.p,
                      "repeats": a.repeats, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
