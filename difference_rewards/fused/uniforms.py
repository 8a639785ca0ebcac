"""numpy's float32 uniforms drawn in C (``pcg64.c``) from a Generator's own PCG64 state.

:func:`uniform_filler` returns ``fill(rng, out)``: the same numbers, and the same state
afterwards, as ``rng.random(out=out, dtype=np.float32)``, about twice as fast; numpy's
own draw where the kernel does not build or the generator is not PCG64.
"""
from __future__ import annotations

import ctypes
from typing import Callable

import numpy as np

from .build import KernelUnavailable, load

_MASK = (1 << 64) - 1


def _numpy_fill(rng: np.random.Generator, out: np.ndarray) -> None:
    rng.random(out=out, dtype=np.float32)


def uniform_filler() -> Callable[[np.random.Generator, np.ndarray], None]:
    try:
        lib = load("pcg64")
    except KernelUnavailable:
        return _numpy_fill
    fn = lib.dr_pcg64_fill_f32
    fn.restype = None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64]
    # the call's state words and spare bits, allocated once per filler, not per call
    words, has, buf = (ctypes.c_uint64 * 4)(), ctypes.c_int32(), ctypes.c_uint32()
    at = [ctypes.addressof(x) for x in (words, has, buf)]

    def fill(rng: np.random.Generator, out: np.ndarray) -> None:
        bg = rng.bit_generator
        if type(bg) is not np.random.PCG64 or not (out.flags.c_contiguous and out.flags.writeable
                                                   and out.dtype == np.float32):
            return _numpy_fill(rng, out)
        state = bg.state
        inner = state["state"]
        s, inc = inner["state"], inner["inc"]
        words[0], words[1], words[2], words[3] = s >> 64, s & _MASK, inc >> 64, inc & _MASK
        has.value, buf.value = state["has_uint32"], state["uinteger"]
        fn(at[0], at[1], at[2], out.ctypes.data, out.size)
        inner["state"] = (words[0] << 64) | words[1]
        state["has_uint32"], state["uinteger"] = has.value, buf.value
        bg.state = state

    return fill
