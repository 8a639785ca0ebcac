"""The fused bar steps (``bar_steps.c``) behind the value-table learner.

:class:`FusedBar` runs a run of steps of every trial in C: epsilon-greedy choice
from the learner's uniforms (its numpy streams' numbers, drawn in C by
``uniforms.py``), attendance, G, the reward (G, D, or D_hat with the table
approximator) and the table updates. The numpy code stays the reference:
tests/test_fused.py checks both against each other.
"""
from __future__ import annotations

import ctypes
import weakref

import numpy as np

from ..approximators.table import TableApproximator
from ..domains.bar import BarDomain
from ..rewards.evaluations import ApproxDifferenceReward, DifferenceReward, GlobalReward
from .build import choose, load
from .uniforms import uniform_filler

_COUNTERFACTUALS = {"default": 0, "taken": 1, "expected": 2}
_EMA = {"eq": 0, "algorithm2": 1}


class _Params(ctypes.Structure):
    _fields_ = [(n, ctypes.c_int32) for n in ("T", "N", "K", "block", "first", "n", "reward", "counterfactual",
                                               "default_action", "ema", "approx_ema", "second_fresh")] + \
               [(n, ctypes.c_float) for n in ("epsilon", "scale", "alpha", "approx_alpha", "alpha_c",
                                                "approx_alpha_c", "p_other", "p_greedy")] + \
               [("capacity", ctypes.c_double)]


def unsupported(learner) -> str | None:
    if learner.cfg.exploration != "epsilon_greedy":
        return f"learner.exploration={learner.cfg.exploration}"
    if type(learner.domain) is not BarDomain:
        return f"domain {type(learner.domain).__name__}"
    if type(learner.reward) not in (GlobalReward, DifferenceReward, ApproxDifferenceReward):
        return f"reward {type(learner.reward).__name__} (not in the kernel)"
    approx = getattr(learner.reward, "approximator", None)
    if approx is not None and type(approx) is not TableApproximator:
        return f"approximator {type(approx).__name__}"
    return None


def _ptr(a: np.ndarray | None, kind):
    return None if a is None else a.ctypes.data_as(ctypes.POINTER(kind))


class FusedBar:
    def __init__(self, learner):
        self.lib = load("bar_steps")
        self.lib.dr_bar_steps.restype = ctypes.c_int
        f32, f64, i64 = (ctypes.POINTER(t) for t in (ctypes.c_float, ctypes.c_double, ctypes.c_int64))
        i32 = ctypes.POINTER(ctypes.c_int32)
        self.lib.dr_bar_steps.argtypes = [ctypes.POINTER(_Params), f32, f32, f32, i32, i32, f64, f64, i64, f32]
        # each agent's runner-up action, kept by the kernel across calls for the greedy
        # array it was computed with (a new greedy array, after V was replaced, resets it)
        self._second, self._second_for = None, None
        self.learner = weakref.proxy(learner)  # owned by it: no cycle (see fused/rover.py)
        self.fill = uniform_filler()
        c, dom = learner.cfg, learner.domain
        approx = getattr(learner.reward, "approximator", None)
        self.approx = approx
        K, eps = dom.n_actions, float(c.epsilon)
        code = {"GlobalReward": 0, "DifferenceReward": 1, "ApproxDifferenceReward": 2}[type(learner.reward).__name__]
        self.base = dict(
            K=K, reward=code, block=learner.RNG_BLOCK,
            counterfactual=_COUNTERFACTUALS[approx.cfg.counterfactual] if approx is not None else 0,
            default_action=approx.cfg.default_action if approx is not None else 0,
            ema=_EMA[c.ema], approx_ema=_EMA[approx.cfg.ema] if approx is not None else 0,
            epsilon=eps, scale=float(np.float32(K / eps)) if eps > 0 else 0.0, alpha=c.alpha,
            approx_alpha=approx.cfg.alpha if approx is not None else 0.0,
            alpha_c=1.0 - c.alpha, approx_alpha_c=1.0 - approx.cfg.alpha if approx is not None else 0.0,
            p_other=float(np.float32(eps / K)), p_greedy=float(np.float32((1 - eps) + eps / K)),
            capacity=float(dom.capacity),
        )

    def steps(self, first: int, n: int, greedy: np.ndarray, window: np.ndarray):
        """Steps ``first..first+n-1`` of the current uniform block; each step's G is
        added to ``window [T]`` and ``greedy [T, N]`` (int32) is kept current. Returns
        the last step's G ``[T]``, actions ``[T, N]`` and rewards ``[T, N]``."""
        L = self.learner
        T, N, _ = L.V.shape
        fresh = self._second_for is not greedy
        if fresh:
            self._second, self._second_for = np.empty((T, N), dtype=np.int32), greedy
        p = _Params(T=T, N=N, first=first, n=n, second_fresh=int(fresh), **self.base)
        g = np.empty(T, dtype=np.float64)
        actions = np.empty((T, N), dtype=np.int64)
        r = np.empty((T, N), dtype=np.float32)
        G_hat = self.approx.G_hat if self.approx is not None else None
        for a in (L.V, L._u) + ((G_hat,) if G_hat is not None else ()):
            assert a.flags.c_contiguous and a.dtype == np.float32
        assert greedy.dtype == np.int32 and window.dtype == np.float64 and greedy.flags.c_contiguous
        rc = self.lib.dr_bar_steps(ctypes.byref(p), _ptr(L.V, ctypes.c_float), _ptr(G_hat, ctypes.c_float),
                                   _ptr(L._u, ctypes.c_float), _ptr(greedy, ctypes.c_int32),
                                   _ptr(self._second, ctypes.c_int32),
                                   _ptr(window, ctypes.c_double), _ptr(g, ctypes.c_double),
                                   _ptr(actions, ctypes.c_int64), _ptr(r, ctypes.c_float))
        if rc != 0:
            raise MemoryError("the fused bar steps could not allocate their scratch memory")
        return g, actions, r


def fused_or_reason(learner, engine: str):
    """A FusedBar for ``learner`` and ``"fused"``, or None and ``"eager (<why>)"``."""
    return choose(engine, lambda: unsupported(learner), lambda: FusedBar(learner))
