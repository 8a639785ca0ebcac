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


def take_rows(x: Tensor, index: Tensor) -> Tensor:
    """``x [R, N, M, P]`` rows picked along M by ``index [R, N, K]`` -> ``[R, N, K, P]``.

    The same as ``torch.gather`` with the index expanded over P, as one row copy
    per pick: several times faster on a CPU than an elementwise gather, and
    ``index_select`` about twice as fast as indexing with ``[]``."""
    R, N, M, P = x.shape
    base = torch.arange(R * N, device=x.device).view(R, N, 1) * M
    return x.reshape(R * N * M, P).index_select(0, (base + index).reshape(-1)).view(R, N, index.shape[-1], P)


@dataclass
class Layers:
    """A batch of networks in compute layout, for the per-step hot path.

    ``W1 [in, *batch, hidden]``, ``b1 [*batch, hidden]``, ``W2 [out, *batch, hidden]``,
    ``b2 [*batch, out]``. With the input (or output) index leading, each term of a
    layer is one fused multiply-add over contiguous ``[*batch, hidden]`` slices,
    about 4x faster on a CPU than a batched matmul of thousands of 8x16 matrices.
    """

    W1: Tensor
    b1: Tensor
    W2: Tensor
    b2: Tensor


def to_layers(shape: MLPShape, flat: Tensor) -> Layers:
    W1, b1, W2, b2 = shape.split(flat)
    nd = flat.dim() - 1
    lead = list(range(nd))
    return Layers(
        W1=W1.permute(nd, *lead, nd + 1).contiguous(),
        b1=b1.contiguous(),
        W2=W2.permute(nd + 1, *lead, nd).contiguous(),
        b2=b2.contiguous(),
    )


def to_flat(shape: MLPShape, layers: Layers) -> Tensor:
    nd = layers.b1.dim() - 1
    lead = list(range(1, nd + 1))
    W1 = layers.W1.permute(*lead, 0, nd + 1).flatten(-2)
    W2 = layers.W2.permute(*lead, nd + 1, 0).flatten(-2)
    return torch.cat([W1, layers.b1, W2, layers.b2], dim=-1)


def layers_hidden(layers: Layers, x: Tensor, n_inputs: int | None = None) -> Tensor:
    """tanh(x W1 + b1); only the first ``n_inputs`` inputs if given (the rest are 0)."""
    h = layers.b1.expand(*x.shape[:-1], layers.b1.shape[-1]).clone()
    for i in range(n_inputs if n_inputs is not None else x.shape[-1]):
        h.addcmul_(x[..., i : i + 1], layers.W1[i])
    return h.tanh_()


def layers_output(layers: Layers, h: Tensor, out_tanh: bool) -> Tensor:
    y = torch.stack([(h * layers.W2[o]).sum(-1) for o in range(layers.W2.shape[0])], dim=-1) + layers.b2
    return y.tanh_() if out_tanh else y


def layers_forward(layers: Layers, x: Tensor, out_tanh: bool, n_inputs: int | None = None) -> Tensor:
    return layers_output(layers, layers_hidden(layers, x, n_inputs), out_tanh)


def layers_sgd_step(layers: Layers, x: Tensor, target: Tensor, lr: float, shared_dim: int | None = None) -> Tensor:
    """:func:`sgd_step` in compute layout: one backpropagation step on
    0.5 (f(x) - target)^2, in place; returns the prediction before the step.

    With ``shared_dim``, the networks lack that batch dim of ``x`` (one network
    serves all its entries) and their gradients are averaged over it.
    """
    L = layers
    if shared_dim is not None:  # weights lead with the in/out index, biases do not
        d = shared_dim
        L = Layers(layers.W1.unsqueeze(d + 1), layers.b1.unsqueeze(d), layers.W2.unsqueeze(d + 1), layers.b2.unsqueeze(d))
    h = layers_hidden(L, x)
    w2 = L.W2[0]
    err = (h * w2).sum(-1) + L.b2[..., 0] - target
    pred = err + target
    dh = err.unsqueeze(-1) * w2 * (1 - h * h)
    e = err.unsqueeze(-1)
    if shared_dim is None:  # one fused pass over all of W1: x_i * dh for every input i
        layers.W1.addcmul_(x.movedim(-1, 0).unsqueeze(-1), dh.unsqueeze(0), value=-lr)
        layers.b1.add_(dh, alpha=-lr)
        layers.W2[0].addcmul_(e, h, value=-lr)
        layers.b2.add_(e, alpha=-lr)
    else:
        d = shared_dim
        for i in range(x.shape[-1]):
            layers.W1[i].sub_(lr * (x[..., i : i + 1] * dh).mean(d))
        layers.b1.sub_(lr * dh.mean(d))
        layers.W2[0].sub_(lr * (e * h).mean(d))
        layers.b2.sub_(lr * e.mean(d))
    return pred
