"""A qsac circuit as a torch layer: :class:`QuantumLayer` maps inputs ``(batch, n_inputs)``
to the readout ``<Z_q>`` ``(batch, n_qubits)``, with the circuit's angles as trainable
parameters, so a hybrid torch model (dense -> circuit -> dense) trains end to end.

Forward calls :meth:`qsac.Circuit.forward` (keeping the final states), backward the adjoint
vector-Jacobian product :meth:`qsac.Circuit.gradient` from those states: one forward and one
backward sweep per training step, in the tensors' dtype (float32 or float64), on the CPU,
with the GIL released. Import this module explicitly (``import qsac.torch``): ``import qsac``
does not need torch.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from qsac._native import Circuit

__all__ = ["QuantumFunction", "QuantumLayer"]


def _numpy(t: torch.Tensor) -> np.ndarray:
    # A copy: the arrays are kept for backward, and an in-place update of the tensor between
    # forward and backward must not change them (torch's version counter does not see them).
    return t.detach().cpu().numpy().copy()


class QuantumFunction(torch.autograd.Function):
    """``z = circuit(params, inputs)``; backward: ``(dL/dparams, dL/dinputs)`` by the adjoint
    method. ``params`` and ``inputs`` must have one dtype (float32 or float64)."""

    @staticmethod
    def forward(ctx, circuit: Circuit, params: torch.Tensor, inputs: torch.Tensor, parallel: bool):
        """``<Z_q>`` of every sample, ``(batch, n_qubits)``; keeps the final states for
        backward."""
        p, x = _numpy(params), _numpy(inputs)
        z, states = circuit.forward(p, x, parallel=parallel)
        ctx.circuit, ctx.parallel = circuit, parallel
        ctx.arrays = (p, x)
        ctx.states = states
        ctx.devices = (params.device, inputs.device)
        return torch.from_numpy(z).to(inputs.device)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_z: torch.Tensor):
        """The adjoint vector-Jacobian product: ``(None, dL/dparams, dL/dinputs, None)``."""
        p, x = ctx.arrays
        # The kept states serve one backward; a second one (retain_graph) simulates again.
        states, ctx.states = ctx.states, None
        g = _numpy(grad_z).astype(p.dtype, copy=False)
        dp, dx = ctx.circuit.gradient(
            p, x, g, method="adjoint", states=states, parallel=ctx.parallel
        )
        d_params = torch.from_numpy(dp).to(ctx.devices[0]) if ctx.needs_input_grad[1] else None
        d_inputs = torch.from_numpy(dx).to(ctx.devices[1]) if ctx.needs_input_grad[2] else None
        return None, d_params, d_inputs, None


class QuantumLayer(nn.Module):
    """A circuit with its angles as an ``nn.Parameter``.

    Args:
        circuit: a :class:`qsac.Circuit` (for example ``Circuit.reuploading(8, 20)``).
        init: ``"uniform"`` (angles uniform in ``[-pi, pi)`` from torch's generator) or
            ``"circuit"`` (the circuit's own ``params``, e.g. from its JSON file).
        dtype: ``torch.float32`` (default) or ``torch.float64``; inputs are cast to it.
        parallel: let Rust split the batch over its thread pool.
    """

    def __init__(
        self,
        circuit: Circuit,
        *,
        init: str = "uniform",
        dtype=torch.float32,
        parallel: bool = False,
    ):
        """Wraps ``circuit`` and draws (or copies) its angles into ``self.weight``; arguments
        as in the class docstring."""
        super().__init__()
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        self.circuit = circuit
        self.parallel = parallel
        if init == "uniform":
            w = (torch.rand(circuit.n_params, dtype=dtype) * 2.0 - 1.0) * math.pi
        elif init == "circuit":
            w = torch.as_tensor(circuit.params, dtype=dtype).clone()
        else:
            raise ValueError(f"init must be 'uniform' or 'circuit', got {init!r}")
        self.weight = nn.Parameter(w)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """``<Z_q>`` of each row of ``inputs`` ``(batch, n_inputs)``: ``(batch, n_qubits)``."""
        if inputs.dim() != 2 or inputs.shape[1] != self.circuit.n_inputs:
            raise ValueError(
                f"inputs: expected shape (batch, {self.circuit.n_inputs}), "
                f"got {tuple(inputs.shape)}"
            )
        return QuantumFunction.apply(
            self.circuit, self.weight, inputs.to(self.weight.dtype), self.parallel
        )

    def extra_repr(self) -> str:
        """The circuit's sizes, for ``print(model)``."""
        c = self.circuit
        return f"n_qubits={c.n_qubits}, n_inputs={c.n_inputs}, n_params={c.n_params}"
