"""A custom ansatz from Python: :class:`CircuitBuilder` adds gates one by one, each angle a
trainable parameter, an input feature (the encoding) or a constant, and builds a
:class:`qsac.Circuit` that simulates and differentiates like the templates.

Example, a two-qubit re-uploading layer with an ``RY`` encoding::

    b = CircuitBuilder(2)
    for q in range(2):
        b.gate("ry", q, input=q)          # encode feature q on qubit q
        b.gate("rz", q, param=b.new_param(0.1))
    b.gate("cx", 0, 1)
    circ = b.build()                      # Circuit(n_qubits=2, n_params=2, n_inputs=2, ...)
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Union

from qsac._native import Circuit

__all__ = ["CircuitBuilder"]

Index = Union[int, Sequence[int]]


class CircuitBuilder:
    """Builds a circuit on ``n_qubits`` wires gate by gate.

    Every method that adds a gate returns the builder, so calls chain. Gate names are those of
    the JSON circuit format (``docs/circuits.md``): ``id x y z h s sdg t tdg sx rx ry rz p u3
    cx cy cz swap crx cry crz rxx ryy rzz``. Wire 0 is the most significant bit, as in
    PennyLane. Bad input (an unknown gate, a wire out of range, the wrong number of angles)
    raises ``ValueError`` when :meth:`build` checks it, naming the op.
    """

    def __init__(self, n_qubits: int):
        """An empty circuit on ``n_qubits`` wires (a positive integer), with no parameters yet."""
        if not isinstance(n_qubits, int) or n_qubits < 1:
            raise ValueError(f"n_qubits must be a positive integer, got {n_qubits!r}")
        self.n_qubits = n_qubits
        self._ops: list = []
        self._params: list[float] = []

    def new_param(self, init: float = 0.0) -> int:
        """A fresh trainable parameter with default value ``init``; returns its index."""
        if not math.isfinite(init):
            raise ValueError(f"init must be finite, got {init}")
        self._params.append(float(init))
        return len(self._params) - 1

    def gate(
        self,
        name: str,
        *wires: int,
        param: Optional[Index] = None,
        input: Optional[Index] = None,
        angle: Optional[Union[float, Sequence[float]]] = None,
    ) -> "CircuitBuilder":
        """Appends gate ``name`` on ``wires``. A gate with angles takes exactly one of
        ``param`` (parameter indices from :meth:`new_param`; an index used twice shares the
        parameter), ``input`` (input-feature indices: the data encoding) or ``angle``
        (constants in radians); a multi-angle gate (``u3``) takes a list of them."""
        given = [k for k, v in (("param", param), ("input", input), ("angle", angle)) if v is not None]
        if len(given) > 1:
            raise ValueError(f"{name}: give one of param, input or angle, not {given}")
        if not given:
            angles = []
        else:
            kind = {"param": "param", "input": "input", "angle": "const"}[given[0]]
            value = {"param": param, "input": input, "angle": angle}[given[0]]
            values = list(value) if isinstance(value, (list, tuple)) else [value]
            angles = [(kind, float(v)) for v in values]
            if kind == "param":
                for v in angles:
                    if v[1] >= len(self._params) or v[1] < 0:
                        raise ValueError(
                            f"{name}: parameter {int(v[1])} does not exist (new_param() makes one)"
                        )
        self._ops.append((name, [int(w) for w in wires], angles))
        return self

    def build(self) -> Circuit:
        """The :class:`qsac.Circuit` of the ops so far; its ``params`` are the defaults given
        to :meth:`new_param`."""
        return Circuit.from_ops(self.n_qubits, self._ops, list(self._params))

    def __len__(self) -> int:
        return len(self._ops)
