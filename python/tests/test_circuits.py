"""Circuits on numpy: agreement with the CLI's `circuit eval` on the committed circuit files,
the three gradient methods against each other, kept forward states, float32, QASM and JSON
round trips, shape and dtype errors naming the argument, and the GIL released."""

import threading
import time

import numpy as np
import pytest
from conftest import CIRCUIT_FILES
from qsac import Circuit

METHODS = ["adjoint", "parameter-shift", "finite-diff"]


def random_problem(circ, batch, seed=0, dtype=np.float64):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-np.pi, np.pi, circ.n_params).astype(dtype)
    x = rng.uniform(-1, 1, (batch, circ.n_inputs)).astype(dtype)
    g = rng.normal(size=(batch, circ.n_qubits)).astype(dtype)
    return p, x, g


@pytest.mark.parametrize("path", CIRCUIT_FILES, ids=lambda p: p.stem)
@pytest.mark.parametrize("method", METHODS)
def test_circuit_files_agree_with_the_cli(cli, path, method):
    want = cli.circuit_eval(path, method)
    circ = Circuit.from_json(path.read_text())
    z = circ.expectations()
    np.testing.assert_allclose(z[0], want["z"], rtol=0, atol=1e-14)
    values, d_params, d_inputs = circ.observable_gradient(method=method)
    assert d_params.shape == (1, circ.n_params) and d_inputs.shape == (1, 0)
    np.testing.assert_allclose(d_params[0], want["gradient"], rtol=0, atol=1e-14)
    if want["expectation"] is None:
        assert not circ.has_observable
        np.testing.assert_allclose(values, [sum(want["z"])], atol=1e-14)
    else:
        np.testing.assert_allclose(circ.expectation(), [want["expectation"]], atol=1e-14)
        np.testing.assert_allclose(values, [want["expectation"]], atol=1e-14)
    if method == "adjoint" and not circ.has_observable:
        # Without an observable the file's gradient is that of sum_q <Z_q>: the VJP with ones.
        dp, _ = circ.gradient()
        np.testing.assert_allclose(dp, want["gradient"], atol=1e-13)


@pytest.mark.parametrize(
    "circ",
    [
        Circuit.reuploading(3, 3),
        Circuit.strongly_entangling(4, 2),
        Circuit.reuploading(2, 2, encode_last=False),
        Circuit.reuploading(4, 2, entangler="all-to-all"),
    ],
    ids=["reuploading", "strongly_entangling", "reuploading_no_last", "reuploading_all_to_all"],
)
def test_the_three_methods_agree(circ):
    p, x, g = random_problem(circ, batch=4, seed=1)
    adj = circ.gradient(p, x, g, method="adjoint")
    ps = circ.gradient(p, x, g, method="parameter-shift")
    fd = circ.gradient(p, x, g, method="finite-diff")
    for a, b, c in zip(adj, ps, fd):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
        np.testing.assert_allclose(a, c, rtol=0, atol=1e-7)
    assert adj[0].shape == (circ.n_params,) and adj[1].shape == (4, circ.n_inputs)
    assert np.abs(adj[0]).max() > 1e-3, "not a trivially zero gradient"


def test_vjp_is_the_contraction_of_per_sample_gradients():
    """Σ_b Σ_q g[b,q] d<Z_q>_b, built from the per-qubit per-sample gradients."""
    circ = Circuit.reuploading(3, 2)
    p, x, g = random_problem(circ, batch=3, seed=2)
    dp, dx = circ.gradient(p, x, g)
    want_p, want_x = np.zeros_like(dp), np.zeros_like(dx)
    for q in range(circ.n_qubits):
        onehot = np.zeros_like(g)
        onehot[:, q] = 1.0
        for b in range(3):
            e = np.zeros_like(g)
            e[b, q] = 1.0
            gp, gx = circ.gradient(p, x, e)
            want_p += g[b, q] * gp
            want_x += g[b, q] * gx
    np.testing.assert_allclose(dp, want_p, atol=1e-12)
    np.testing.assert_allclose(dx, want_x, atol=1e-12)
    # Finite differences of the forward itself.
    h = 1e-6
    k = 5
    pp, pm = p.copy(), p.copy()
    pp[k] += h
    pm[k] -= h
    num = (np.sum(g * circ.expectations(pp, x)) - np.sum(g * circ.expectations(pm, x))) / (2 * h)
    assert dp[k] == pytest.approx(num, abs=1e-7)


def test_kept_states_give_the_same_gradient_once():
    circ = Circuit.reuploading(4, 3)
    p, x, g = random_problem(circ, batch=37, seed=3)
    z, states = circ.forward(p, x)
    np.testing.assert_array_equal(z, circ.expectations(p, x))
    assert states.available and states.batch == 37
    dp, dx = circ.gradient(p, x, g, states=states)
    dp0, dx0 = circ.gradient(p, x, g)
    np.testing.assert_allclose(dp, dp0, atol=1e-12)
    np.testing.assert_allclose(dx, dx0, atol=1e-12)
    assert not states.available
    with pytest.raises(RuntimeError, match="single use"):
        circ.gradient(p, x, g, states=states)
    _, other = Circuit.reuploading(4, 3).forward(p, x)
    with pytest.raises(ValueError, match="another circuit"):
        circ.gradient(p, x, g, states=other)
    _, s32 = circ.forward(p.astype(np.float32), x.astype(np.float32))
    with pytest.raises(TypeError, match="other float dtype"):
        circ.gradient(p, x, g, states=s32)
    _, s = circ.forward(p, x)
    with pytest.raises(ValueError, match="only the adjoint"):
        circ.gradient(p, x, g, states=s, method="parameter-shift")


def test_float32_computes_in_float32():
    circ = Circuit.reuploading(4, 3)
    p, x, g = random_problem(circ, batch=8, seed=4)
    z64 = circ.expectations(p, x)
    dp64, dx64 = circ.gradient(p, x, g)
    p32, x32, g32 = (a.astype(np.float32) for a in (p, x, g))
    z32 = circ.expectations(p32, x32)
    dp32, dx32 = circ.gradient(p32, x32, g32)
    assert z32.dtype == dp32.dtype == dx32.dtype == np.float32
    np.testing.assert_allclose(z32, z64, atol=1e-5)
    np.testing.assert_allclose(dp32, dp64, atol=1e-4)
    np.testing.assert_allclose(dx32, dx64, atol=1e-4)
    # Finite differences run in float64 whatever the dtype, and return the arguments' dtype.
    dpf, _ = circ.gradient(p32, x32, g32, method="finite-diff")
    assert dpf.dtype == np.float32
    np.testing.assert_allclose(dpf, dp64, atol=1e-4)
    # Lists take the dtype of the arrays beside them (float64 when there are none).
    assert circ.expectations(p32, x.tolist()).dtype == np.float32
    assert circ.expectations(p.tolist(), x.tolist()).dtype == np.float64


def test_parallel_equals_serial():
    circ = Circuit.reuploading(6, 4)
    p, x, g = random_problem(circ, batch=300, seed=5, dtype=np.float32)
    np.testing.assert_array_equal(circ.expectations(p, x, parallel=True), circ.expectations(p, x))
    for a, b in zip(circ.gradient(p, x, g, parallel=True), circ.gradient(p, x, g)):
        np.testing.assert_allclose(a, b, atol=1e-5)


def test_non_contiguous_arrays_are_read_correctly():
    circ = Circuit.reuploading(3, 2)
    p, x, _ = random_problem(circ, batch=6, seed=6)
    wide = np.zeros((6, 6))
    wide[:, ::2] = x
    view = wide[:, ::2]
    assert not view.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(circ.expectations(p, view), circ.expectations(p, x))
    np.testing.assert_array_equal(
        circ.expectations(p, np.asfortranarray(x)), circ.expectations(p, x)
    )


def test_shape_errors_name_the_argument_and_the_expected_shape():
    circ = Circuit.reuploading(4, 2)  # 20 params, 4 inputs
    p, x, g = random_problem(circ, batch=3)
    cases = [
        (lambda: circ.expectations(p[:-1], x), r"params: expected shape \(20,\), got \(19,\)"),
        (
            lambda: circ.expectations(p.reshape(4, 5), x),
            r"params: expected shape \(20,\), got \(4, 5\)",
        ),
        (
            lambda: circ.expectations(p, x[:, :3]),
            r"inputs: expected shape \(batch, 4\), got \(3, 3\)",
        ),
        (lambda: circ.expectations(p, x[0]), r"inputs: expected shape \(batch, 4\), got \(4,\)"),
        (lambda: circ.expectations(p, x[:0]), r"batch >= 1"),
        (lambda: circ.expectations(p), r"inputs: this circuit reads 4 input feature"),
        (lambda: circ.gradient(p, x, g[:2]), r"cotangent: expected shape \(3, 4\), got \(2, 4\)"),
        (lambda: circ.gradient(p, x, g, method="backprop"), r"method: `backprop` is not one of"),
        (lambda: circ.gradient(p, x, g, method="finite-diff", step=0.0), r"step must be"),
    ]
    for call, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            call()
    bad = p.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="parameter 3 is not finite"):
        circ.expectations(bad, x)


def test_reuploading_entanglers():
    # On 4 qubits per layer: the ring has 4 CNOTs, the linear chain 3, all-to-all 6.
    kinds = ["ring", "linear", "all-to-all"]
    n_ops = {e: Circuit.reuploading(4, 2, entangler=e).n_ops for e in kinds}
    assert n_ops["ring"] == Circuit.reuploading(4, 2).n_ops
    assert n_ops["ring"] - n_ops["linear"] == 2 and n_ops["all-to-all"] - n_ops["ring"] == 4
    with pytest.raises(ValueError, match='entangler must be "ring", "linear" or "all-to-all", not'):
        Circuit.reuploading(4, 2, entangler="star")


def test_dtype_errors():
    circ = Circuit.reuploading(2, 2)
    p, x, g = random_problem(circ, batch=2)
    with pytest.raises(
        TypeError, match="params: expected a float32 or float64 array, got dtype int64"
    ):
        circ.expectations(np.zeros(circ.n_params, dtype=np.int64), x)
    with pytest.raises(
        TypeError, match="inputs: expected a float32 or float64 array, got dtype complex128"
    ):
        circ.expectations(p, x.astype(np.complex128))
    with pytest.raises(TypeError, match="inputs is float32 but params is float64"):
        circ.expectations(p, x.astype(np.float32))
    with pytest.raises(TypeError, match="cotangent is float32 but params is float64"):
        circ.gradient(p, x, g.astype(np.float32))
    with pytest.raises(TypeError, match="inputs: not convertible"):
        circ.expectations(p, [[1.0, "a"], [2.0, 3.0]])


def test_json_errors_name_the_field_and_round_trip():
    with pytest.raises(ValueError, match=r"ops\[1\].*unknown gate `rq`"):
        Circuit.from_json(
            '{"qubits": 2, "ops": [{"gate": "h", "wires": [0]}, {"gate": "rq", "wires": [1]}]}'
        )
    with pytest.raises(ValueError, match=r"ops\[0\].wires.*wire 5 out of range"):
        Circuit.from_json('{"qubits": 2, "ops": [{"gate": "h", "wires": [5]}]}')
    for path in CIRCUIT_FILES:
        c = Circuit.from_json(path.read_text())
        back = Circuit.from_json(c.to_json())
        np.testing.assert_array_equal(back.params, c.params)
        np.testing.assert_array_equal(back.expectations(), c.expectations())
        np.testing.assert_array_equal(back.expectation(), c.expectation())


def test_qasm_round_trip_and_trainable_angles():
    c = Circuit.from_json((CIRCUIT_FILES[0].parent / "all_gates.json").read_text())
    text = c.to_qasm()
    assert text.startswith("OPENQASM 2.0;")
    fixed = Circuit.from_qasm(text)
    assert fixed.n_params == 0
    np.testing.assert_allclose(fixed.expectations(), c.expectations(), atol=1e-14)
    trainable = Circuit.from_qasm(text, trainable=True)
    n_angles = sum(1 for line in text.splitlines() if "(" in line and not line.startswith("gate"))
    assert trainable.n_params >= n_angles > 0
    np.testing.assert_allclose(trainable.expectations(), c.expectations(), atol=1e-14)
    adj = trainable.gradient(method="adjoint")[0]
    ps = trainable.gradient(method="parameter-shift")[0]
    np.testing.assert_allclose(adj, ps, atol=1e-10)
    with pytest.raises(ValueError, match="qasm line 2"):
        Circuit.from_qasm("OPENQASM 2.0;\nfoo q[0];")


def test_templates():
    c = Circuit.reuploading(8, 20)
    assert (c.n_qubits, c.n_inputs, c.n_params) == (8, 8, 3 * 8 * 19 + 2 * 8)
    assert np.all(c.params == 0)
    assert Circuit.strongly_entangling(4, 3).n_params == 36
    with pytest.raises(ValueError, match="qubits must be in 1..=30"):
        Circuit.reuploading(0, 2)
    with pytest.raises(ValueError, match="layers must be at least 1"):
        Circuit.reuploading(3, 0)
    assert "n_qubits=8" in repr(c)


def test_the_gil_is_released_while_rust_computes():
    circ = Circuit.reuploading(10, 20)
    p, x, g = random_problem(circ, batch=256, seed=7, dtype=np.float32)
    t0 = time.perf_counter()
    circ.gradient(p, x, g)
    one_call = time.perf_counter() - t0
    done = threading.Event()

    def work():
        for _ in range(3):
            circ.gradient(p, x, g)
        done.set()

    ticks = 0
    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        ticks += 1
    t.join()
    # Holding the GIL, Rust would leave this loop a switch interval (5 ms) now and then; with
    # the GIL released it spins freely for the ~3 calls.
    assert ticks > 300 * max(one_call * 1e3, 1.0), (ticks, one_call)
