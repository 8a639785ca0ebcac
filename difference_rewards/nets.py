"""Batched two-layer networks kept as flat parameter vectors, one per individual.

A population of networks is a tensor ``[..., n_params]``; evolution mutates it as a
vector and evaluation views it as layers, so thousands of small networks run as one
batched matmul (no module objects, no Python loop over networks). Layout of a flat
vector: W1 (in x hidden, row-major), b1 (hidden), W2 (hidden x out), b2 (out).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

Tensor = torch.Tensor


@dataclass(frozen=True)
class MLPShape:
    n_in: int
    hidden: int
    n_out: int

    @property
    def n_params(self) -> int:
        return self.n_in * self.hidden + self.hidden + self.hidden * self.n_out + self.n_out

    def split(self, flat: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Views W1 ``[..., in, hidden]``, b1, W2 ``[..., hidden, out]``, b2."""
        i, h, o = self.n_in, self.hidden, self.n_out
        lead = flat.shape[:-1]
        a, b, c = i * h, i * h + h, i * h + h + h * o
        return (
            flat[..., :a].reshape(*lead, i, h),
            flat[..., a:b],
            flat[..., b:c].reshape(*lead, h, o),
            flat[..., c:],
        )


def hidden_layer(shape: MLPShape, flat: Tensor, x: Tensor) -> Tensor:
    """tanh(x W1 + b1) for a network per batch element: ``x [..., in]`` -> ``[..., hidden]``."""
    W1, b1, _, _ = shape.split(flat)
    return torch.tanh(torch.matmul(x.unsqueeze(-2), W1).squeeze(-2) + b1)


def forward(shape: MLPShape, flat: Tensor, x: Tensor, out_tanh: bool) -> Tensor:
    """The whole network: ``[..., in]`` -> ``[..., out]``; tanh on the output if asked."""
    _, _, W2, b2 = shape.split(flat)
    y = torch.matmul(hidden_layer(shape, flat, x).unsqueeze(-2), W2).squeeze(-2) + b2
    return torch.tanh(y) if out_tanh else y


def sgd_step(shape: MLPShape, flat: Tensor, x: Tensor, target: Tensor, lr: float,
             reduce_dims: tuple[int, ...] = ()) -> Tensor:
    """One backpropagation step on 0.5 (f(x) - target)^2 for a linear-output net.

    ``flat`` is updated in place and the prediction before the step is returned.
    ``x [..., in]`` and ``target [...]`` are batched like ``flat``; with
    ``reduce_dims`` several samples share one network and their gradients are
    averaged over those dims (``flat`` then lacks them).
    """
    if shape.n_out != 1:
        raise ValueError("sgd_step fits a scalar output")
    W1, b1, W2, b2 = shape.split(flat)
    if reduce_dims:
        for d in sorted(reduce_dims):
            W1, b1, W2, b2 = (t.unsqueeze(d) for t in (W1, b1, W2, b2))
    h = torch.tanh(torch.matmul(x.unsqueeze(-2), W1).squeeze(-2) + b1)  # [..., H]
    w2 = W2[..., 0]
    y = (h * w2).sum(-1) + b2[..., 0]
    err = y - target  # dL/dy
    g_b2 = err.unsqueeze(-1)
    g_W2 = (err.unsqueeze(-1) * h).unsqueeze(-1)
    dh = err.unsqueeze(-1) * w2 * (1 - h * h)
    g_b1 = dh
    g_W1 = x.unsqueeze(-1) * dh.unsqueeze(-2)
    grad = torch.cat([g_W1.flatten(-2), g_b1, g_W2.flatten(-2), g_b2], dim=-1)
    if reduce_dims:
        grad = grad.mean(dim=reduce_dims)
    flat.sub_(lr * grad)
    return y
