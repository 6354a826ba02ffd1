#!/usr/bin/env python3
"""Side-by-side timing of the paper's circuits on qsac and the Python quantum simulators.

Circuit (same as ``qsac_circuits::templates::reuploading(n, L)``): per layer ``RX(x_q)`` on
every qubit, then ``RX RY RZ`` (trainable) on every qubit, then the CNOT ring
``(0,1), (1,2), ..., (n-1,0)`` (just ``(0,1)`` on 2 qubits); the last layer has the encoding,
``RY RZ`` and the ring. Readout ``<Z_q>`` on every qubit. Timed per tool and config:
``forward_ms`` (batched ``<Z_q>``) and ``gradient_ms`` (one call returning the value and the
gradient of ``sum_b sum_q <Z_q>_b`` with respect to every trainable angle **and** every input),
medians of several runs, one thread where the tool lets us set it.

Configs: actor (6 qubits x 5 layers) and critic (8 x 20), batch 256 and 1; complex64 and
complex128 where the tool allows. qsac is run through its CLI
(``qsac bench gradients --json``), f32 against complex64, f64 against complex128.

Needs (pip, into a virtualenv): numpy, jax, tensorcircuit-ng,
pennylane, pennylane-lightning, qulacs. Missing tools are skipped.

Run:  cargo build --release --bin qsac
      python3 benches/compare/circuits_tools.py --out benches/compare/circuits_results.json
Options: --tools tc,tc_scan,pl_jax,lightning,qulacs,qsac  --configs actor,critic  --batches 256,1
         --repeats 5  --qsac target/release/qsac
"""

import os

# One thread everywhere: set before the libraries load.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import argparse
import json
import subprocess
import sys
import tempfile
import time

import numpy as np

from ansatz import n_params, ring

CONFIGS = {"actor": (6, 5), "critic": (8, 20)}


def median_ms(f, repeats):
    f()  # warm-up (and jit compile)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1e3)
    return float(np.median(ts))


def data(n, layers, batch, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, n_params(n, layers)), rng.uniform(-1, 1, (batch, n))


# ---------------------------------------------------------------------------------------------
def time_jax(circuit_z, n, layers, batch, dtype, repeats):
    """Forward and value-and-gradient (angles and inputs) of a one-sample jax circuit, vmapped
    over the batch and jitted."""
    import jax
    import jax.numpy as jnp

    batched = jax.vmap(circuit_z, in_axes=(None, 0))
    return time_batched(batched, n, layers, batch, dtype, repeats)


def time_batched(batched, n, layers, batch, dtype, repeats):
    """Forward and value-and-gradient (angles and inputs) of a jax function of
    ``(theta, xs)`` returning ``batch x n`` expectations, jitted."""
    import jax
    import jax.numpy as jnp

    fwd = jax.jit(batched)
    loss = lambda th, xs: jnp.sum(batched(th, xs))
    vg = jax.jit(jax.value_and_grad(loss, argnums=(0, 1)))
    fdt = jnp.float64 if dtype == "complex128" else jnp.float32
    th, xs = data(n, layers, batch)
    th, xs = jnp.asarray(th, fdt), jnp.asarray(xs, fdt)
    f = median_ms(lambda: fwd(th, xs).block_until_ready(), repeats)
    g = median_ms(lambda: jax.block_until_ready(vg(th, xs)), repeats)
    return f, g


def bench_tc(n, layers, batch, dtype, repeats):
    import jax
    import jax.numpy as jnp
    import tensorcircuit as tc

    jax.config.update("jax_enable_x64", dtype == "complex128")
    tc.set_backend("jax")
    tc.set_dtype(dtype)

    def circuit_z(theta, x):
        c = tc.Circuit(n)
        k = 0
        for l in range(layers):
            last = l == layers - 1
            for q in range(n):
                c.rx(q, theta=x[q])
            for q in range(n):
                for g in (("ry", "rz") if last else ("rx", "ry", "rz")):
                    getattr(c, g)(q, theta=theta[k])
                    k += 1
            for a, b in ring(n):
                c.cnot(a, b)
        return jnp.stack([jnp.real(c.expectation_ps(z=[q])) for q in range(n)])

    return time_jax(circuit_z, n, layers, batch, dtype, repeats)


def tc_scan_circuit(n, layers):
    """The re-uploading circuit for tensorcircuit-ng with ``jax.lax.scan`` over the repeated
    layers (``<Z_q>`` of one sample); needs the jax backend set."""
    import jax
    import jax.numpy as jnp
    import tensorcircuit as tc

    def layer(state, x, th, last):
        c = tc.Circuit(n, inputs=state)
        for q in range(n):
            c.rx(q, theta=x[q])
        gates = ("ry", "rz") if last else ("rx", "ry", "rz")
        for q in range(n):
            for j, g in enumerate(gates):
                getattr(c, g)(q, theta=th[q * len(gates) + j])
        for a, b in ring(n):
            c.cnot(a, b)
        return c

    def circuit_z(theta, x):
        body = theta[: 3 * n * (layers - 1)].reshape(layers - 1, 3 * n)
        state = tc.Circuit(n).state()
        state, _ = jax.lax.scan(lambda s, th: (layer(s, x, th, False).state(), None),
                                state, body)
        c = layer(state, x, theta[3 * n * (layers - 1):], True)
        return jnp.stack([jnp.real(c.expectation_ps(z=[q])) for q in range(n)])

    return circuit_z


def bench_tc_scan(n, layers, batch, dtype, repeats):
    """tensorcircuit-ng with ``jax.lax.scan`` over the repeated layers: the idiom its docs give
    for deep circuits, since XLA then compiles one layer instead of the unrolled circuit (the
    unrolled critic did not compile within 5 minutes here)."""
    import jax
    import jax.numpy as jnp
    import tensorcircuit as tc

    jax.config.update("jax_enable_x64", dtype == "complex128")
    tc.set_backend("jax")
    tc.set_dtype(dtype)
    circuit_z = tc_scan_circuit(n, layers)
    return time_jax(circuit_z, n, layers, batch, dtype, repeats)


def pl_circuit(qml, n, layers):
    def body(theta, x):
        k = 0
        for l in range(layers):
            last = l == layers - 1
            for q in range(n):
                qml.RX(x[..., q], wires=q)
            for q in range(n):
                for g in ((qml.RY, qml.RZ) if last else (qml.RX, qml.RY, qml.RZ)):
                    g(theta[k], wires=q)
                    k += 1
            for a, b in ring(n):
                qml.CNOT(wires=[a, b])
        return [qml.expval(qml.PauliZ(q)) for q in range(n)]

    return body


def bench_pl_jax(n, layers, batch, dtype, repeats):
    import jax
    import jax.numpy as jnp
    import pennylane as qml

    jax.config.update("jax_enable_x64", dtype == "complex128")
    dev = qml.device("default.qubit", wires=n)
    qn = qml.QNode(pl_circuit(qml, n, layers), dev, interface="jax", diff_method="backprop")
    return time_batched(lambda th, xs: jnp.stack(qn(th, xs)), n, layers, batch, dtype, repeats)


def bench_lightning(n, layers, batch, dtype, repeats):
    import pennylane as qml
    from pennylane import numpy as pnp

    dev = qml.device("lightning.qubit", wires=n, c_dtype=np.dtype(dtype))
    qn = qml.QNode(pl_circuit(qml, n, layers), dev, diff_method="adjoint")
    th0, xs0 = data(n, layers, batch)

    def loss(th, x):
        return qml.math.sum(qml.math.stack(qn(th, x)))

    grad = qml.grad(loss, argnums=[0, 1])

    # Lightning has no parameter broadcasting with adjoint: one sample at a time.
    def fwd():
        for b in range(batch):
            qn(th0, xs0[b])

    def vg():
        for b in range(batch):
            th = pnp.array(th0, requires_grad=True)
            x = pnp.array(xs0[b], requires_grad=True)
            grad(th, x)
            loss(th, x)

    reps = max(1, repeats if batch == 1 else 1)
    return median_ms(fwd, reps), median_ms(vg, reps)


def bench_qulacs(n, layers, batch, dtype, repeats):
    import qulacs
    from qulacs import Observable, ParametricQuantumCircuit, QuantumState
    from qulacs.gate import CNOT

    th0, xs0 = data(n, layers, batch)
    # qulacs rotations are exp(+i θ P / 2): negate the angles to get RX(θ) = exp(-i θ X / 2).
    circ = ParametricQuantumCircuit(n)
    enc_idx, par_idx = [], []
    k = 0
    for l in range(layers):
        last = l == layers - 1
        for q in range(n):
            enc_idx.append((circ.get_parameter_count(), q))
            circ.add_parametric_RX_gate(q, 0.0)
        for q in range(n):
            for g in (("Y", "Z") if last else ("X", "Y", "Z")):
                par_idx.append((circ.get_parameter_count(), k))
                getattr(circ, f"add_parametric_R{g}_gate")(q, 0.0)
                k += 1
        for a, b in ring(n):
            circ.add_gate(CNOT(a, b))
    obs = Observable(n)
    for q in range(n):
        obs.add_operator(1.0, f"Z {q}")
    zs = []
    for q in range(n):
        o = Observable(n)
        o.add_operator(1.0, f"Z {q}")
        zs.append(o)
    state = QuantumState(n)

    def bind(b):
        for i, q in enc_idx:
            circ.set_parameter(i, -xs0[b, q])
        for i, kk in par_idx:
            circ.set_parameter(i, -th0[kk])

    def fwd():
        for b in range(batch):
            bind(b)
            state.set_zero_state()
            circ.update_quantum_state(state)
            [o.get_expectation_value(state) for o in zs]

    def vg():
        for b in range(batch):
            bind(b)
            state.set_zero_state()
            circ.update_quantum_state(state)
            obs.get_expectation_value(state)
            circ.backprop(obs)  # d/d(every parametric gate), inputs included

    return median_ms(fwd, repeats), median_ms(vg, repeats)


def bench_qsac(n, layers, batch, dtype, repeats, exe):
    prec = "f32" if dtype == "complex64" else "f64"
    out = subprocess.run(
        [exe, "bench", "gradients", "--qubits", str(n), "--layers", str(layers),
         "--batch", str(batch), "--method", "adjoint", "--precision", prec,
         "--repeats", str(max(repeats, 5)), "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    r = json.loads(out)
    return r["forward_ms"], r["gradient_ms"]


TOOLS = {
    "tc": ("tensorcircuit-ng (jax jit)", bench_tc, ("complex64", "complex128")),
    "tc_scan": ("tensorcircuit-ng (jax jit, scan over layers)", bench_tc_scan,
                ("complex64", "complex128")),
    "pl_jax": ("pennylane default.qubit (jax jit backprop)", bench_pl_jax,
               ("complex64", "complex128")),
    "qulacs": ("qulacs (backprop, per sample)", bench_qulacs, ("complex128",)),
    "lightning": ("pennylane lightning.qubit (adjoint, per sample)", bench_lightning,
                  ("complex64", "complex128")),
}


def run_isolated(tool, config, batch, dtype, repeats, timeout=None):
    """Each JAX config in its own process: x64 mode and dtypes are process-global."""
    code = (
        "import json,sys; sys.path.insert(0, %r); import circuits_tools as m; "
        "f,g = m.TOOLS[%r][1](*m.CONFIGS[%r], %d, %r, %d); print(json.dumps([f,g]))"
        % (os.path.dirname(os.path.abspath(__file__)), tool, config, batch, dtype, repeats)
    )
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=os.environ.copy(), timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"no result within {timeout} s (jit compile included)")
    if p.returncode != 0:
        raise RuntimeError(p.stderr.strip().splitlines()[-1] if p.stderr else "failed")
    return json.loads(p.stdout.strip().splitlines()[-1])


def add_ratios(rows):
    """Ratio to qsac, like with like (complex64 vs f32, complex128 vs f64)."""
    q = {(r["config"], r["batch"], r["dtype"]): r for r in rows if r["tool"] == "qsac"}
    for r in rows:
        ref = q.get((r["config"], r["batch"], r["dtype"]))
        if ref and r["tool"] != "qsac":
            r["gradient_ratio_to_qsac"] = r["gradient_ms"] / ref["gradient_ms"]
            r["forward_ratio_to_qsac"] = r["forward_ms"] / ref["forward_ms"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tools", default="qsac,tc,pl_jax,qulacs,lightning")
    ap.add_argument("--configs", default="actor,critic")
    ap.add_argument("--batches", default="256,1")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--qsac", default="target/release/qsac")
    ap.add_argument("--skip-slow", action="store_true",
                    help="skip lightning at batch 256 (seconds per call)")
    ap.add_argument("--timeout", type=float, default=600,
                    help="seconds per tool and config (XLA compiles of the critic are slow)")
    ap.add_argument("--out", default="benches/compare/circuits_results.json")
    a = ap.parse_args()
    rows = []
    meta = dict(machine=os.uname().nodename, cpus=os.cpu_count(), argv=sys.argv[1:],
                note="one thread where settable; medians; gradient_ms includes the forward")

    def save():
        add_ratios(rows)
        d = os.path.dirname(os.path.abspath(a.out))
        with tempfile.NamedTemporaryFile("w", delete=False, dir=d) as t:
            json.dump(dict(meta=meta, results=rows), t, indent=1)
        os.replace(t.name, a.out)  # atomic: readers never see half a file
    for config in a.configs.split(","):
        n, layers = CONFIGS[config]
        for batch in [int(b) for b in a.batches.split(",")]:
            for tool in a.tools.split(","):
                dtypes = ("complex64", "complex128") if tool == "qsac" else TOOLS[tool][2]
                for dtype in dtypes:
                    if a.skip_slow and tool == "lightning" and batch > 1:
                        continue
                    try:
                        if tool == "qsac":
                            name = "qsac (adjoint VJP, %s)" % ("f32" if dtype == "complex64" else "f64")
                            f, g = bench_qsac(n, layers, batch, dtype, a.repeats, a.qsac)
                        else:
                            name = TOOLS[tool][0]
                            f, g = run_isolated(tool, config, batch, dtype, a.repeats,
                                                a.timeout)
                    except Exception as e:  # a missing tool is reported, not fatal
                        print(f"skip {tool} {config} b{batch} {dtype}: {e}", file=sys.stderr)
                        continue
                    row = dict(tool=tool, name=name, config=config, qubits=n, layers=layers,
                               batch=batch, dtype=dtype, forward_ms=f, gradient_ms=g)
                    rows.append(row)
                    save()
                    print(f"{config:6} b{batch:<3} {dtype:10} {name:48} fwd {f:10.3f} ms  "
                          f"fwd+grad {g:10.3f} ms", flush=True)
    save()
    print("\nratio (tool fwd+grad / qsac fwd+grad, same precision):")
    for r in rows:
        if "gradient_ratio_to_qsac" in r:
            print(f"  {r['config']:6} b{r['batch']:<3} {r['dtype']:10} {r['name']:48} "
                  f"{r['gradient_ratio_to_qsac']:8.1f}x")


if __name__ == "__main__":
    main()
