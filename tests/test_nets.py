"""The compute layout of batched networks agrees with the flat layout and autograd."""
import torch

from difference_rewards.nets import (
    MLPShape,
    forward,
    layers_forward,
    layers_sgd_step,
    sgd_step,
    to_flat,
    to_layers,
)


def test_layers_roundtrip_and_forward():
    g = torch.Generator().manual_seed(0)
    shape = MLPShape(8, 16, 2)
    flat = torch.randn(2, 3, 4, shape.n_params, generator=g, dtype=torch.float64)
    x = torch.randn(2, 3, 4, 8, generator=g, dtype=torch.float64)
    layers = to_layers(shape, flat)
    assert layers.W1.shape == (8, 2, 3, 4, 16) and layers.W2.shape == (2, 2, 3, 4, 16)
    torch.testing.assert_close(to_flat(shape, layers), flat)
    torch.testing.assert_close(layers_forward(layers, x, out_tanh=True), forward(shape, flat, x, out_tanh=True))
    # leaving out trailing inputs equals feeding zeros there
    x0 = x.clone()
    x0[..., 5:] = 0
    torch.testing.assert_close(layers_forward(layers, x, False, n_inputs=5), forward(shape, flat, x0, False))


def test_layers_sgd_step_equals_flat_sgd_step():
    g = torch.Generator().manual_seed(1)
    shape = MLPShape(10, 6, 1)
    flat = torch.randn(3, 4, shape.n_params, generator=g, dtype=torch.float64)
    x = torch.randn(3, 4, 10, generator=g, dtype=torch.float64)
    y = torch.randn(3, 4, generator=g, dtype=torch.float64)
    ref = flat.clone()
    pred_ref = sgd_step(shape, ref, x, y, 0.05)
    layers = to_layers(shape, flat)
    pred = layers_sgd_step(layers, x, y, 0.05)
    torch.testing.assert_close(pred, pred_ref)
    torch.testing.assert_close(to_flat(shape, layers), ref)
    shared_ref = flat[:, 0].clone()
    sgd_step(shape, shared_ref, x, y, 0.05, reduce_dims=(1,))
    shared = to_layers(shape, flat[:, 0].clone())
    layers_sgd_step(shared, x, y, 0.05, shared_dim=1)
    torch.testing.assert_close(to_flat(shape, shared), shared_ref)
