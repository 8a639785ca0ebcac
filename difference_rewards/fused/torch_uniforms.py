"""torch.rand's float32 numbers drawn in C (``mt19937.c``) from a Generator's own state.

torch draws them one call per number (about 18 ns each here); a CCEA generation of
10 rovers draws about 57,000. :func:`rand_fn` returns ``rand(generator, *shape,
out=None)``, which gives the same numbers and leaves the generator in the same state
as ``torch.rand(*shape, generator=generator)``. It checks that against torch itself
first, so a torch whose generator state is laid out otherwise gets torch's own draw.
"""
from __future__ import annotations

import ctypes
from typing import Callable

import torch

from .build import KernelUnavailable, load

STATE_BYTES = 5056  # sizeof(CPUGeneratorImplState) in the torch versions whose layout mt19937.c reads


def _torch_rand(generator: torch.Generator, *shape: int, out: torch.Tensor | None = None) -> torch.Tensor:
    if out is not None:
        return torch.rand(out.shape, generator=generator, out=out)
    return torch.rand(*shape, generator=generator)


def rand_fn() -> Callable[..., torch.Tensor]:
    """The C draw where it builds and agrees with torch, else torch.rand (CPU, float32)."""
    try:
        lib = load("mt19937")
    except KernelUnavailable:
        return _torch_rand
    fn = lib.dr_mt_rand_f32
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64]

    def rand(generator: torch.Generator, *shape: int, out: torch.Tensor | None = None) -> torch.Tensor:
        """``torch.rand(*shape)``, or into ``out`` (contiguous float32) in place"""
        state = generator.get_state()
        if out is None:
            out = torch.empty(*shape, dtype=torch.float32)
        elif out.dtype != torch.float32 or not out.is_contiguous():
            raise ValueError("rand(out=...) takes a contiguous float32 tensor")
        fn(state.data_ptr(), out.data_ptr(), out.numel())
        generator.set_state(state)
        return out

    return rand if _agrees(rand) else _torch_rand


def _agrees(rand) -> bool:
    """The same numbers and end state as torch over sizes that cross the 624-word
    regeneration, with normal draws (and their cached spare) interleaved."""
    ours, theirs = torch.Generator().manual_seed(20161), torch.Generator().manual_seed(20161)
    if ours.get_state().numel() != STATE_BYTES:
        return False
    try:
        for n in (1, 5, 623, 624, 625, 1300, 0, 3):
            if not torch.equal(rand(ours, n), torch.rand(n, generator=theirs)):
                return False
            torch.randn(3, generator=ours), torch.randn(3, generator=theirs)
        return torch.equal(ours.get_state(), theirs.get_state())
    except RuntimeError:  # set_state refused the state: another layout
        return False
