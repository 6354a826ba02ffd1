#!/usr/bin/env python3
"""Same-run side-by-side timing of ONE circuit at a time (batch 1, complex128) on qsac,
qiskit-aer, qulacs, qsim (qsimcirq) and PennyLane lightning.qubit, at 1 and 2 threads, from 6
to 24 qubits (issue #24, "performance beyond the paper's sizes").

Circuits, every one written as a qsac circuit file (``docs/circuits.md``) that every tool
reads back, so all of them run the same gate list:

- ``reup-N`` (and ``critic-8x20``): ``qsac_circuits::templates::reuploading(N, L)``: per
  layer ``RX(x_q)`` on every qubit, ``RX RY RZ`` (trainable) on every qubit, the CNOT ring
  ``(0,1), ..., (N-1,0)``; the last layer has the encoding, ``RY RZ`` and the ring. The
  inputs ``x`` are fixed seeded constants (a circuit file has no input features), so the
  gradient is with respect to the trainable angles only, as for every other tool.
- ``random-N``: ``--random-layers`` layers of one seeded random rotation (RX, RY or RZ,
  trainable) on every qubit, then CNOTs on a seeded random perfect matching of the qubits.

Per tool, thread count and circuit, in its own subprocess (so thread settings take effect):
``forward`` (all ``<Z_q>``) and ``gradient`` (one call returning the gradient of
``sum_q <Z_q>`` with respect to every trainable angle, its forward included): qsac adjoint
(``qsac bench gradients --circuit``), lightning.qubit ``diff_method="adjoint"``, qulacs
``ParametricQuantumCircuit.backprop``; Aer (statevector, fusion on) and qsim forward only.
Medians of ``--repeats`` after one warm-up call, min and max beside them. Every tool's
``<Z_q>`` and gradient are checked against ``qsac circuit eval`` (1e-9; qsim, which only has
complex64, 1e-5): the script stops with exit status 1 at the first disagreement.

Part (c), the 8x20 critic at batch 1: qsac ``--method parameter-shift`` against qsac adjoint
and lightning.qubit ``diff_method="parameter-shift"``, and qsac's parameter-shift time over
one qsac forward at batch ``2P+1`` of the same circuit (the goal: a shift gradient costing
about 2P batched forwards).

Threads: ``OMP_NUM_THREADS`` (lightning, qulacs, Aer), Aer ``max_parallel_threads``, qsim
``cpu_threads``, qsac ``RAYON_NUM_THREADS`` (with ``--threads`` at more than one thread,
serial kernels at one). On a loaded machine OpenMP's default spin-waiting makes the 2-thread
runs of the OpenMP tools 10 to 100 times slower (measured: qsim 16 qubits 680 ms instead of
8 ms); ``--omp-wait-policy passive`` is the fairer setting there, the default (unset) is
what a user gets. It is recorded in the output's ``meta``.

Run:  cargo build --release --bin qsac
      /tmp/venv-bench/bin/python benches/compare/large_tools.py --out large_results.json
Test: ... --quick   (6 and 8 qubits, 2 repeats)
Options: --qubits 6,8,12,16,20,24  --tools qsac,lightning,qulacs,aer,qsim  --threads 1,2
         --circuits reup,random,critic  --layers 5  --random-layers 5  --repeats 5
         --repeats-large 3 (from --large-from 22 qubits)  --mem-limit-gb 8  --no-shift
         --omp-wait-policy passive  --timeout 1800  --qsac target/release/qsac
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from ansatz import n_params, ring

HERE = os.path.dirname(os.path.abspath(__file__))
TOOLS = ("qsac", "qsac-f32", "lightning", "qulacs", "aer", "qsim")
# Bytes a tool holds at once, in complex128 state vectors of 16 * 2^n bytes, for the skip
# rule only. Measured as the growth of peak RSS from 16 to 20 qubits (reup, 2026-12-18):
# lightning adjoint +230 MB (14 vectors), qulacs backprop +92 MB (6); qsac's adjoint holds
# about 2 (docs/performance.md); Aer one plus fusion's; qsim's complex64 half of one.
STATES_HELD = {"qsac": 3, "qsac-f32": 2, "lightning": 16, "qulacs": 6, "aer": 2, "qsim": 1}
# complex64: qsim (its only precision) and qsac in f32, to compare like with like; every
# other row is complex128: 1e-9.
TOLERANCE = {"qsim": 1e-5, "qsac-f32": 1e-5}


# ---------------------------------------------------------------------------------------
# Circuits: built once here, written as qsac circuit files, read back by every worker.

def reuploading(n, layers, seed):
    """``templates::reuploading(n, layers)`` with its inputs bound to seeded constants."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, n)
    ops, k = [], 0
    for l in range(layers):
        last = l == layers - 1
        ops += [{"gate": "rx", "wires": [q], "angle": float(x[q])} for q in range(n)]
        for q in range(n):
            for g in (("ry", "rz") if last else ("rx", "ry", "rz")):
                ops.append({"gate": g, "wires": [q], "param": k})
                k += 1
        ops += [{"gate": "cx", "wires": [a, b]} for a, b in ring(n)]
    assert k == n_params(n, layers)  # the template's parameter count
    params = rng.uniform(-np.pi, np.pi, k)
    return {"qubits": n, "params": [float(p) for p in params], "ops": ops}


def random_circuit(n, layers, seed):
    """Per layer one random trainable rotation per qubit, then CNOTs on a random perfect
    matching (an odd qubit out sits the layer's CNOTs out)."""
    rng = np.random.default_rng(seed)
    ops, k = [], 0
    for _ in range(layers):
        for q in range(n):
            ops.append({"gate": str(rng.choice(["rx", "ry", "rz"])), "wires": [q], "param": k})
            k += 1
        perm = rng.permutation(n)
        ops += [{"gate": "cx", "wires": [int(perm[2 * i]), int(perm[2 * i + 1])]}
                for i in range(n // 2)]
    params = rng.uniform(-np.pi, np.pi, k)
    return {"qubits": n, "params": [float(p) for p in params], "ops": ops}


def read_circuit(path):
    """``(n, params, ops)`` with ops ``(gate, wires, param index or None, angle)``; only the
    gates this script writes."""
    with open(path) as f:
        c = json.load(f)
    ops = []
    for op in c["ops"]:
        g = op["gate"]
        if g not in ("rx", "ry", "rz", "cx"):
            raise ValueError(f"{path}: gate {g!r} is not one this script writes")
        if g == "cx":
            ops.append((g, op["wires"], None, None))
        elif "param" in op:
            ops.append((g, op["wires"], op["param"], c["params"][op["param"]]))
        else:
            ops.append((g, op["wires"], None, op["angle"]))
    return c["qubits"], np.array(c["params"], dtype=np.float64), ops


# ---------------------------------------------------------------------------------------
# Workers: one tool, one thread count, one circuit per process. Each returns timings, its
# <Z_q> and (where it has one) its gradient for the parent to check.

def timed(f, repeats):
    f()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1e3)
    return {"median": float(np.median(ts)), "min": min(ts), "max": max(ts)}


def work_qsac(path, threads, repeats, exe, method="adjoint", batch=1, precision="f64"):
    cmd = [exe, "bench", "gradients", "--circuit", path, "--batch", str(batch),
           "--method", method, "--precision", precision, "--repeats", str(repeats), "--json"]
    if threads > 1:
        cmd.append("--threads")  # rayon kernels on RAYON_NUM_THREADS threads
    r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    span = lambda w: {"median": r[f"{w}_ms"], "min": r[f"{w}_min_ms"], "max": r[f"{w}_max_ms"]}
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"version": qsac_version(exe), "forward": span("forward"),
            "gradient": span("gradient"), "params": r["params"], "child_rss_kib": rss}


def work_lightning(path, threads, repeats, diff_method="adjoint"):
    from importlib.metadata import version

    import pennylane as qml
    from pennylane import numpy as pnp

    n, theta, ops = read_circuit(path)
    dev = qml.device("lightning.qubit", wires=n, c_dtype=np.complex128)
    gates = {"rx": qml.RX, "ry": qml.RY, "rz": qml.RZ}

    def body(th):
        for g, w, k, a in ops:
            if g == "cx":
                qml.CNOT(wires=w)
            else:
                gates[g](th[k] if k is not None else a, wires=w[0])

    @qml.qnode(dev, diff_method=None)
    def zs(th):
        body(th)
        return [qml.expval(qml.PauliZ(q)) for q in range(n)]

    # One observable, sum_q Z_q: one adjoint sweep rather than n.
    @qml.qnode(dev, diff_method=diff_method)
    def total(th):
        body(th)
        return qml.expval(qml.sum(*[qml.PauliZ(q) for q in range(n)]))

    grad = qml.grad(total)
    th = pnp.array(theta, requires_grad=True)
    out = {"version": f"pennylane_lightning {version('pennylane_lightning')} "
                      f"(pennylane {qml.__version__})",
           "forward": timed(lambda: zs(theta), repeats),
           "gradient": timed(lambda: grad(th), repeats)}
    out["z"] = [float(v) for v in zs(theta)]
    out["grad"] = [float(v) for v in grad(th)]
    return out


def work_qulacs(path, threads, repeats):
    import qulacs
    from qulacs import Observable, ParametricQuantumCircuit, QuantumState
    from qulacs.gate import CNOT, RX

    # qulacs' sign of rotations has changed between versions: measure it (RX(0.3)|0>,
    # <Y> = -sin 0.3 for exp(-iθX/2)) rather than trust one.
    s = QuantumState(1)
    RX(0, 0.3).update_quantum_state(s)
    y = Observable(1)
    y.add_operator(1.0, "Y 0")
    sign = -1.0 if y.get_expectation_value(s) > 0 else 1.0  # qulacs angle = sign * ours

    n, theta, ops = read_circuit(path)
    circ = ParametricQuantumCircuit(n)
    slot = []  # our parameter index of each parametric gate, in qulacs' order
    fixed = {"rx": qulacs.gate.RX, "ry": qulacs.gate.RY, "rz": qulacs.gate.RZ}
    for g, w, k, a in ops:
        if g == "cx":
            circ.add_gate(CNOT(w[0], w[1]))
        elif k is None:
            circ.add_gate(fixed[g](w[0], sign * a))
        else:
            slot.append(k)
            getattr(circ, f"add_parametric_R{g[1].upper()}_gate")(w[0], sign * a)
    zs = []
    for q in range(n):
        o = Observable(n)
        o.add_operator(1.0, f"Z {q}")
        zs.append(o)
    total = Observable(n)
    for q in range(n):
        total.add_operator(1.0, f"Z {q}")
    state = QuantumState(n)

    def fwd():
        state.set_zero_state()
        circ.update_quantum_state(state)
        return [o.get_expectation_value(state) for o in zs]

    # backprop runs the circuit from |0> itself: the forward is inside this call.
    out = {"version": "qulacs " + qulacs.__version__, "forward": timed(fwd, repeats),
           "gradient": timed(lambda: circ.backprop(total), repeats)}
    g = np.zeros(len(theta))
    for i, d in enumerate(circ.backprop(total)):
        g[slot[i]] += sign * d
    out["z"] = [float(v) for v in fwd()]
    out["grad"] = g.tolist()
    return out


def work_aer(path, threads, repeats):
    import qiskit
    import qiskit_aer
    from qiskit import QuantumCircuit, transpile
    from qiskit.quantum_info import SparsePauliOp
    from qiskit_aer import AerSimulator

    n, theta, ops = read_circuit(path)
    qc = QuantumCircuit(n)
    for g, w, k, a in ops:
        if g == "cx":
            qc.cx(w[0], w[1])
        else:
            getattr(qc, g)(float(a), w[0])
    # Qiskit numbers qubits little-endian; a Z on qubit q is still the Z of our wire q.
    for q in range(n):
        qc.save_expectation_value(SparsePauliOp("Z"), [q], label=f"z{q}")
    sim = AerSimulator(method="statevector", precision="double", fusion_enable=True,
                       max_parallel_threads=threads, max_parallel_experiments=1)
    tqc = transpile(qc, sim, optimization_level=0)

    def fwd():
        data = sim.run(tqc, shots=1).result().data(0)
        return [float(np.real(data[f"z{q}"])) for q in range(n)]

    out = {"version": f"qiskit-aer {qiskit_aer.__version__} (qiskit {qiskit.__version__})",
           "forward": timed(fwd, repeats)}
    out["z"] = fwd()
    return out


def work_qsim(path, threads, repeats):
    import cirq
    import qsimcirq

    n, theta, ops = read_circuit(path)
    qs = cirq.LineQubit.range(n)
    gates = {"rx": cirq.rx, "ry": cirq.ry, "rz": cirq.rz}  # exp(-iθP/2), as qsac
    circ = cirq.Circuit()
    for g, w, k, a in ops:
        if g == "cx":
            circ.append(cirq.CNOT(qs[w[0]], qs[w[1]]))
        else:
            circ.append(gates[g](float(a)).on(qs[w[0]]))
    sim = qsimcirq.QSimSimulator(qsimcirq.QSimOptions(cpu_threads=threads))
    obs = [cirq.Z(q) for q in qs]

    def fwd():
        return [float(np.real(v)) for v in sim.simulate_expectation_values(circ, obs)]

    out = {"version": f"qsimcirq {qsimcirq.__version__} (cirq {cirq.__version__}; complex64)",
           "forward": timed(fwd, repeats)}
    out["z"] = fwd()
    return out


def worker(a):
    if a.worker in ("qsac", "qsac-f32"):
        precision = "f32" if a.worker == "qsac-f32" else "f64"
        out = work_qsac(a.file, a.threads, a.repeats, a.qsac, a.method, a.batch, precision)
    elif a.worker == "lightning":
        out = work_lightning(a.file, a.threads, a.repeats, a.method)
    else:
        out = {"qulacs": work_qulacs, "aer": work_aer, "qsim": work_qsim}[a.worker](
            a.file, a.threads, a.repeats)
    out["rss_kib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps(out))


# ---------------------------------------------------------------------------------------
# Parent: circuits, one subprocess per (tool, threads, circuit), checks, table.

_QSAC_VERSION = {}


def qsac_version(exe):
    if exe not in _QSAC_VERSION:
        v = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout.strip()
        rev = subprocess.run(["git", "-C", HERE, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip()
        _QSAC_VERSION[exe] = f"{v} ({rev})" if rev else v
    return _QSAC_VERSION[exe]


def thread_env(threads):
    env = os.environ.copy()
    for k in ("OMP_NUM_THREADS", "RAYON_NUM_THREADS", "MKL_NUM_THREADS",
              "OPENBLAS_NUM_THREADS"):
        env[k] = str(threads)
    return env


def run_worker(tool, path, threads, repeats, a, method="adjoint", batch=1):
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", tool, "--file", path,
           "--threads", str(threads), "--repeats", str(repeats), "--qsac", a.qsac,
           "--method", method, "--batch", str(batch)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=thread_env(threads),
                       timeout=a.timeout)
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["(no stderr)"])[-1]
        raise RuntimeError(f"{tool} worker failed: {tail}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def qsac_reference(path, exe, method="adjoint"):
    """``qsac circuit eval``: ``<Z_q>`` and the gradient of ``sum_q <Z_q>``, the values every
    tool is checked against."""
    out = subprocess.run([exe, "circuit", "eval", path, "--method", method], check=True,
                         capture_output=True, text=True).stdout
    r = json.loads(out)
    return np.array(r["z"]), np.array(r["gradient"])


def max_err(got, want):
    return float(np.max(np.abs(np.asarray(got) - want))) if len(want) else 0.0


class Disagreement(Exception):
    pass


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--qubits", default="6,8,12,16,20,24")
    ap.add_argument("--tools", default=",".join(TOOLS))
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--circuits", default="reup,random,critic",
                    help="which of reup, random, critic (8x20) to run")
    ap.add_argument("--layers", type=int, default=5, help="re-uploading layers L")
    ap.add_argument("--random-layers", type=int, default=5)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--repeats-large", type=int, default=3,
                    help="repeats from --large-from qubits on (a call takes seconds there)")
    ap.add_argument("--large-from", type=int, default=22)
    ap.add_argument("--mem-limit-gb", type=float, default=8.0,
                    help="skip a tool at a size where its estimated memory exceeds this")
    ap.add_argument("--no-shift", action="store_true", help="skip part (c), parameter shift")
    ap.add_argument("--quick", action="store_true", help="6 and 8 qubits, 2 repeats")
    ap.add_argument("--timeout", type=float, default=1800, help="seconds per worker")
    ap.add_argument("--omp-wait-policy", choices=("active", "passive"),
                    help="OMP_WAIT_POLICY for every worker (default: the libraries' own)")
    ap.add_argument("--qsac", default="target/release/qsac")
    ap.add_argument("--out", default="benches/compare/large_results.json")
    # Worker mode (internal): one tool, one circuit file, one thread count.
    ap.add_argument("--worker", choices=TOOLS, help=argparse.SUPPRESS)
    ap.add_argument("--file", help=argparse.SUPPRESS)
    ap.add_argument("--method", default="adjoint", help=argparse.SUPPRESS)
    ap.add_argument("--batch", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args()
    a.qsac = os.path.abspath(a.qsac)
    if a.worker:
        a.threads = int(a.threads)  # one count per worker
        return worker(a)
    if not os.access(a.qsac, os.X_OK):
        sys.exit(f"no qsac binary at {a.qsac}: cargo build --release --bin qsac")
    if a.quick:
        a.qubits, a.repeats = "6,8", 2
    sizes = [int(q) for q in a.qubits.split(",")]
    tools = a.tools.split(",")
    for t in tools:
        if t not in TOOLS:
            sys.exit(f"unknown tool {t!r}; tools: {','.join(TOOLS)}")
    threads = [int(t) for t in a.threads.split(",")]
    kinds = a.circuits.split(",")
    tmp = tempfile.mkdtemp(prefix="qsac-large-tools-")
    if a.omp_wait_policy:
        os.environ["OMP_WAIT_POLICY"] = a.omp_wait_policy.upper()  # workers inherit it

    circuits = []  # (name, qubits, file)
    def write(name, c):
        path = os.path.join(tmp, name + ".json")
        with open(path, "w") as f:
            json.dump(c, f)
        circuits.append((name, c["qubits"], path, len(c["params"])))
    for n in sizes:
        if "reup" in kinds:
            write(f"reup-{n}x{a.layers}", reuploading(n, a.layers, a.seed + n))
        if "random" in kinds:
            write(f"random-{n}x{a.random_layers}", random_circuit(n, a.random_layers, a.seed + n))
    if "critic" in kinds:
        write("critic-8x20", reuploading(8, 20, a.seed))

    rows = []
    meta = dict(machine=os.uname().nodename, cpus=os.cpu_count(),
                loadavg_start=os.getloadavg(), argv=sys.argv[1:], circuit_dir=tmp,
                omp_wait_policy=os.environ.get("OMP_WAIT_POLICY"),
                note="batch 1, complex128 (qsim complex64); medians after one warm-up; "
                     "gradient_ms includes the forward; sum_q <Z_q> gradient w.r.t. every "
                     "trainable angle")

    def save():
        d = os.path.dirname(os.path.abspath(a.out))
        os.makedirs(d, exist_ok=True)
        meta["loadavg_end"] = os.getloadavg()
        with tempfile.NamedTemporaryFile("w", delete=False, dir=d) as t:
            json.dump(dict(meta=meta, results=rows), t, indent=1)
        os.replace(t.name, a.out)  # atomic: readers never see half a file

    def add(row):
        rows.append(row)
        save()
        f, g = row.get("forward_ms"), row.get("gradient_ms")
        print(f"{row['circuit']:16} {row['tool']:10} t{row['threads']} "
              f"fwd {fmt(f):>10} ms  grad {fmt(g):>10} ms  err {fmt(row.get('agreement_error'), '.1e'):>8}"
              f"  ({row['wall_s']:.0f} s){'  ' + row['note'] if row.get('note') else ''}",
              flush=True)

    def check(row, tool, ref_z, ref_g, out):
        tol = TOLERANCE.get(tool, 1e-9)
        errs = [max_err(out["z"], ref_z)] if "z" in out else []
        if "grad" in out:
            errs.append(max_err(out["grad"], ref_g))
        if not errs:
            # qsac's own rows print no values: f64 is the reference, f32 is held to it by the
            # test suite, not here.
            row["agreement_error"] = None
            row.setdefault("note", "the reference" if tool == "qsac" else "timed only")
            return
        row["agreement_error"] = max(errs)
        row["tolerance"] = tol
        if row["agreement_error"] > tol:
            add(row)
            raise Disagreement(f"{tool} on {row['circuit']} at {row['threads']} thread(s) "
                               f"disagrees with qsac: max |diff| {row['agreement_error']:.3e} "
                               f"> {tol:g} (z err {errs[0]:.3e}"
                               + (f", gradient err {errs[1]:.3e})" if len(errs) > 1 else ")"))

    t_start = time.perf_counter()
    try:
        for name, n, path, n_params in circuits:
            ref_z, ref_g = qsac_reference(path, a.qsac)
            repeats = a.repeats_large if n >= a.large_from else a.repeats
            for tool in tools:
                need_gb = STATES_HELD[tool] * 16 * 2 ** n / 2 ** 30
                for t in threads:
                    row = dict(tool=tool, circuit=name, qubits=n, params=n_params, threads=t,
                               batch=1, repeats=repeats, method=("adjoint" if tool in
                               ("qsac", "qsac-f32", "lightning") else "backprop" if tool == "qulacs"
                               else "forward only"))
                    if need_gb > a.mem_limit_gb:
                        row.update(skipped=True, wall_s=0.0, note=f"skipped: about "
                                   f"{need_gb:.3g} GB > --mem-limit-gb {a.mem_limit_gb:g}")
                        add(row)
                        continue
                    t0 = time.perf_counter()
                    try:
                        out = run_worker(tool, path, t, repeats, a)
                    except (RuntimeError, subprocess.TimeoutExpired) as e:
                        row.update(skipped=True, wall_s=time.perf_counter() - t0,
                                   note=f"failed: {e}")
                        add(row)
                        continue
                    row["wall_s"] = time.perf_counter() - t0
                    fill(row, out)
                    if tool.startswith("qsac") and out["params"] != n_params:
                        raise Disagreement(f"qsac counted {out['params']} parameters in "
                                           f"{name}, the script wrote {n_params}")
                    check(row, tool, ref_z, ref_g, out)
                    add(row)
        if not a.no_shift and "critic" in kinds:
            shift_rows(a, circuits, threads, add, check)
    except Disagreement as e:
        save()
        print(f"\nERROR: {e}\n(rows so far in {a.out})", file=sys.stderr)
        sys.exit(1)
    meta["wall_s"] = time.perf_counter() - t_start
    save()
    print_table(rows)
    print(f"\n{len(rows)} rows in {a.out}; circuit files in {tmp}; "
          f"{meta['wall_s']:.0f} s in all")


def shift_rows(a, circuits, threads, add, check):
    """Part (c): parameter shift of the 8x20 critic at batch 1."""
    name, n, path, n_params = next(c for c in circuits if c[0] == "critic-8x20")
    ref_z, ref_g = qsac_reference(path, a.qsac)
    ps_z, ps_g = qsac_reference(path, a.qsac, "parameter-shift")
    err = max(max_err(ps_z, ref_z), max_err(ps_g, ref_g))
    if err > 1e-9:
        raise Disagreement(f"qsac parameter shift and adjoint disagree on {name}: {err:.3e}")
    circuits_per_shift = 2 * n_params + 1
    shift_repeats = max(2, min(a.repeats, 3))
    for t in threads:
        t0 = time.perf_counter()
        try:
            ps = run_worker("qsac", path, t, a.repeats, a, method="parameter-shift")
            adj = run_worker("qsac", path, t, a.repeats, a)
            wide = run_worker("qsac", path, t, a.repeats, a, batch=circuits_per_shift)
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            add(dict(tool="qsac", circuit=name + " (c)", qubits=n, params=n_params, threads=t,
                     batch=1, repeats=a.repeats, method="parameter-shift", skipped=True,
                     wall_s=time.perf_counter() - t0, note=f"failed: {e}"))
            continue
        ratio = ps["gradient"]["median"] / wide["forward"]["median"]
        for method, out in (("parameter-shift", ps), ("adjoint", adj)):
            row = dict(tool="qsac", circuit=name + " (c)", qubits=n, params=n_params,
                       threads=t, batch=1, repeats=a.repeats, method=method,
                       wall_s=time.perf_counter() - t0,
                       forward_batched_ms=wide["forward"]["median"],
                       forward_batch=circuits_per_shift,
                       shift_to_batched_forward=ratio if method == "parameter-shift" else None,
                       agreement_error=err if method == "parameter-shift" else 0.0)
            fill(row, out)
            add(row)
        t0 = time.perf_counter()
        row = dict(tool="lightning", circuit=name + " (c)", qubits=n, params=n_params,
                   threads=t, batch=1, repeats=shift_repeats, method="parameter-shift")
        try:
            out = run_worker("lightning", path, t, shift_repeats, a, method="parameter-shift")
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            row.update(skipped=True, wall_s=time.perf_counter() - t0, note=f"failed: {e}")
            add(row)
            continue
        row["wall_s"] = time.perf_counter() - t0
        fill(row, out)
        check(row, "lightning", ref_z, ref_g, out)
        add(row)


def fill(row, out):
    row["version"] = out["version"]
    for what in ("forward", "gradient"):
        if what in out:
            s = out[what]
            row[f"{what}_ms"] = s["median"]
            row[f"{what}_min_ms"], row[f"{what}_max_ms"] = s["min"], s["max"]
            row[f"{what}_spread"] = (s["max"] - s["min"]) / s["median"] if s["median"] else 0.0
    row["peak_rss_mib"] = max(out.get("rss_kib", 0), out.get("child_rss_kib", 0)) / 1024


def fmt(v, spec=".3f"):
    return "-" if v is None else format(v, spec)


def print_table(rows):
    print("\n| circuit | qubits | params | tool | threads | method | forward ms (min-max) "
          "| gradient ms (min-max) | max err vs qsac | note |")
    print("| --- | ---: | ---: | --- | ---: | --- | ---: | ---: | ---: | --- |")
    for r in rows:
        def cell(w):
            if r.get(f"{w}_ms") is None:
                return "-"
            return f"{r[f'{w}_ms']:.3f} ({r[f'{w}_min_ms']:.3f}-{r[f'{w}_max_ms']:.3f})"
        note = r.get("note", "")
        if r.get("shift_to_batched_forward"):
            note = (f"shift / one forward at batch {r['forward_batch']} "
                    f"({r['forward_batched_ms']:.3f} ms) = {r['shift_to_batched_forward']:.2f}")
        print(f"| {r['circuit']} | {r['qubits']} | {r['params']} | {r['tool']} | "
              f"{r['threads']} | {r['method']} | {cell('forward')} | {cell('gradient')} | "
              f"{fmt(r.get('agreement_error'), '.1e')} | {note} |")


if __name__ == "__main__":
    main()
