"""The torch layer (skipped without torch): its autograd Function against torch's numerical
gradcheck, kept states vs a second backward, and a hybrid model that trains end to end."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from qsac import Circuit
from qsac.torch import QuantumFunction, QuantumLayer


def test_gradcheck_float64():
    circ = Circuit.reuploading(3, 2)
    torch.manual_seed(0)
    params = torch.rand(circ.n_params, dtype=torch.float64, requires_grad=True)
    inputs = torch.rand(4, circ.n_inputs, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda p, x: QuantumFunction.apply(circ, p, x, False), (params, inputs), eps=1e-6, atol=1e-8
    )


def test_layer_matches_the_numpy_api_and_backward_twice():
    circ = Circuit.reuploading(4, 3)
    layer = QuantumLayer(circ, dtype=torch.float64)
    x = torch.rand(5, 4, dtype=torch.float64, requires_grad=True)
    z = layer(x)
    np.testing.assert_allclose(
        z.detach().numpy(), circ.expectations(layer.weight.detach().numpy(), x.detach().numpy())
    )
    g = torch.randn_like(z)
    (z * g).sum().backward(retain_graph=True)
    first = (layer.weight.grad.clone(), x.grad.clone())
    layer.weight.grad = None
    x.grad = None
    (z * g).sum().backward()  # the kept states are gone: simulates again, same result
    torch.testing.assert_close(layer.weight.grad, first[0])
    torch.testing.assert_close(x.grad, first[1])
    dp, dx = circ.gradient(layer.weight.detach().numpy(), x.detach().numpy(), g.numpy())
    np.testing.assert_allclose(first[0].numpy(), dp, atol=1e-12)
    np.testing.assert_allclose(first[1].numpy(), dx, atol=1e-12)


def test_hybrid_model_trains():
    torch.manual_seed(0)
    circ = Circuit.reuploading(3, 2)
    model = torch.nn.Sequential(
        torch.nn.Linear(2, 3), torch.nn.Tanh(), QuantumLayer(circ), torch.nn.Linear(3, 1)
    )
    x = torch.rand(64, 2) * 2 - 1
    y = 0.6 * x[:, :1] - 0.3 * x[:, 1:] + 0.1
    opt = torch.optim.Adam(model.parameters(), lr=0.05)
    losses = []
    for _ in range(60):
        opt.zero_grad()
        loss = torch.nn.functional.mse_loss(model(x), y)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert model[2].weight.grad is not None and model[0].weight.grad is not None
    assert losses[-1] < 0.5 * losses[0], losses[::10]


def test_layer_rejects_bad_inputs():
    layer = QuantumLayer(Circuit.reuploading(3, 2))
    with pytest.raises(ValueError, match=r"inputs: expected shape \(batch, 3\)"):
        layer(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="init"):
        QuantumLayer(Circuit.reuploading(3, 2), init="zeros")
