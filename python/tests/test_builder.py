"""qsac.CircuitBuilder: a custom ansatz with input encodings, against closed forms and the
same circuit from the JSON format; bad ops are a ValueError naming the op."""

import json

import numpy as np
import pytest
from qsac import Circuit, CircuitBuilder


def test_encoding_and_parameter_match_the_closed_form():
    # <Z> of RY(theta) RX(x)|0> is cos(x) cos(theta).
    b = CircuitBuilder(1)
    b.gate("rx", 0, input=0).gate("ry", 0, param=b.new_param(0.3))
    c = b.build()
    assert (c.n_qubits, c.n_params, c.n_inputs, c.n_ops) == (1, 1, 1, 2)
    np.testing.assert_allclose(c.params, [0.3])
    x = np.array([[0.0], [0.7], [-1.2]])
    theta = np.array([0.3])
    z = c.expectations(theta, x)
    np.testing.assert_allclose(z[:, 0], np.cos(x[:, 0]) * np.cos(0.3), atol=1e-12)
    dp, dx = c.gradient(theta, x, np.ones_like(z))
    np.testing.assert_allclose(dp, [-(np.cos(x[:, 0]) * np.sin(0.3)).sum()], atol=1e-12)
    np.testing.assert_allclose(dx[:, 0], -np.sin(x[:, 0]) * np.cos(0.3), atol=1e-12)
    ps = c.gradient(theta, x, np.ones_like(z), method="parameter-shift")
    np.testing.assert_allclose(ps[0], dp, atol=1e-10)


def test_the_same_circuit_as_its_json_file():
    b = CircuitBuilder(3)
    p = [b.new_param(v) for v in (0.1, -0.4, 0.9)]
    b.gate("h", 0).gate("cx", 0, 1).gate("rx", 1, param=p[0]).gate("crz", 0, 2, param=p[1])
    b.gate("u3", 2, param=[p[2], p[0], p[1]]).gate("rz", 2, angle=0.25)
    built = b.build()
    text = json.dumps({
        "qubits": 3, "params": [0.1, -0.4, 0.9],
        "ops": [{"gate": "h", "wires": [0]}, {"gate": "cx", "wires": [0, 1]},
                {"gate": "rx", "wires": [1], "param": 0}, {"gate": "crz", "wires": [0, 2], "param": 1},
                {"gate": "u3", "wires": [2], "param": [2, 0, 1]},
                {"gate": "rz", "wires": [2], "angle": 0.25}],
    })  # fmt: skip
    from_file = Circuit.from_json(text)
    np.testing.assert_allclose(built.expectations(), from_file.expectations(), atol=1e-12)
    np.testing.assert_allclose(
        built.gradient(method="adjoint")[0], from_file.gradient(method="adjoint")[0], atol=1e-12
    )
    assert json.loads(built.to_json()) == json.loads(from_file.to_json())


def test_a_shared_parameter_and_an_unused_one():
    b = CircuitBuilder(2)
    t = b.new_param(0.5)
    b.new_param(1.0)  # made, never used: still a parameter (gradient 0)
    b.gate("ry", 0, param=t).gate("ry", 1, param=t)
    c = b.build()
    assert c.n_params == 2
    dp, _ = c.gradient()
    np.testing.assert_allclose(dp, [-2 * np.sin(0.5), 0.0], atol=1e-12)


@pytest.mark.parametrize(
    "op, match",
    [
        (lambda b: b.gate("rq", 0), "unknown gate"),
        (lambda b: b.gate("rx", 5, angle=0.1), "op 0"),
        (lambda b: b.gate("rx", 0), "op 0"),
        (lambda b: b.gate("cx", 0, 0), "op 0"),
        (lambda b: b.gate("rx", 0, param=3), "parameter 3 does not exist"),
        (lambda b: b.gate("rx", 0, param=0, angle=0.1), "one of param, input or angle"),
    ],
)
def test_bad_ops_are_named(op, match):
    b = CircuitBuilder(2)
    b.new_param()
    with pytest.raises(ValueError, match=match):
        op(b)
        b.build()


def test_bad_sizes():
    with pytest.raises(ValueError, match="n_qubits"):
        CircuitBuilder(0)
    with pytest.raises(ValueError, match="finite"):
        CircuitBuilder(1).new_param(float("nan"))
    with pytest.raises(ValueError, match="input index"):
        Circuit.from_ops(1, [("rx", [0], [("input", -1.0)])])
    with pytest.raises(ValueError, match="angle kind"):
        Circuit.from_ops(1, [("rx", [0], [("data", 0.0)])])
