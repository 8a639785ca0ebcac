"""The multi-night El Farol bar problem (paper Sec. 4.1, Eqs. 7-8).

N agents each pick one of K nights; x_k is night k's attendance and
G(a) = sum_k x_k exp(-x_k / c). The pure functions below accept integer action
arrays of shape ``[..., n_agents]`` (numpy, or torch tensors converted on entry) and
are batched over every leading axis (trials, samples, ...).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..options.errors import ConfigError
from .outcome import StepOutcome


def _as_numpy(actions) -> np.ndarray:
    if hasattr(actions, "detach"):  # a torch tensor
        actions = actions.detach().cpu().numpy()
    return np.asarray(actions)


def attendance(actions, n_nights: int) -> np.ndarray:
    """x_k: agents on each night. ``[..., n_agents]`` ints -> ``[..., n_nights]`` float64."""
    a = _as_numpy(actions)
    if a.size and (a.min() < 0 or a.max() >= n_nights):
        raise ValueError(f"actions must be night indices in [0, {n_nights}), got {a.min()}..{a.max()}")
    lead = a.shape[:-1]
    rows = a.reshape(-1, a.shape[-1]) if a.ndim else a.reshape(1, 1)
    offsets = (np.arange(rows.shape[0]) * n_nights)[:, None]
    counts = np.bincount((rows + offsets).ravel(), minlength=rows.shape[0] * n_nights)
    return counts.reshape(*lead, n_nights).astype(np.float64)


def night_value(x, capacity: float):
    """x exp(-x/c): one night's share of G (Eq. 8). Works on numpy arrays elementwise."""
    return x * np.exp(-x / capacity)


def global_from_attendance(x: np.ndarray, capacity: float) -> np.ndarray:
    """G from attendance ``[..., n_nights]`` -> ``[...]``."""
    return night_value(x, capacity).sum(axis=-1)


def global_reward(actions, n_nights: int, capacity: float) -> np.ndarray:
    """G(a) = sum_k x_k exp(-x_k/c) (Eq. 8). ``[..., n_agents]`` -> ``[...]``."""
    return global_from_attendance(attendance(actions, n_nights), capacity)


def night_differences(x: np.ndarray, capacity: float) -> np.ndarray:
    """Per night, G minus G with one of its attendees removed: f(x_k) - f(x_k - 1).

    Only night k's term of G changes when an agent leaves night k, so this is the
    difference evaluation of any agent on night k. Empty nights get 0 (no agent
    is there to be evaluated).
    """
    d = night_value(x, capacity) - night_value(np.maximum(x - 1, 0), capacity)
    return np.where(x > 0, d, 0.0)


def difference_rewards(actions, n_nights: int, capacity: float) -> np.ndarray:
    """D_i = G(a) - G(a without agent i) for every agent. ``[..., n_agents]`` -> same shape."""
    a = _as_numpy(actions)
    d = night_differences(attendance(a, n_nights), capacity)
    return np.take_along_axis(d, a.astype(np.intp), axis=-1)


def optimal_global_reward(n_agents: int, n_nights: int, capacity: float) -> float:
    """A reference optimum of G: the best profile that puts p agents on each of m
    nights and spreads the rest evenly over the other nights, searched over m and p.

    For the paper's setting (1000 agents, 10 nights, c = 10) this is 9 nights at
    capacity and 910 agents on the last; tests check it against brute force on
    small problems. Logged as a reference line, never used for learning.
    """
    best = 0.0
    for m in range(0, n_nights + 1):
        rest_nights = n_nights - m
        for per in range(0, n_agents + 1):
            used = per * m
            if used > n_agents:
                break
            rest = n_agents - used
            if rest_nights == 0:
                if rest:
                    continue
                g = m * night_value(per, capacity)
            else:
                q, r = divmod(rest, rest_nights)
                g = (
                    m * night_value(per, capacity)
                    + (rest_nights - r) * night_value(q, capacity)
                    + r * night_value(q + 1, capacity)
                )
            best = max(best, float(g))
    return best


@dataclass
class BarDomain:
    """The bar problem as the learners see it: a discrete action per agent."""

    n_agents: int
    n_nights: int
    capacity: float

    kind = "discrete"

    @property
    def n_actions(self) -> int:
        return self.n_nights

    def evaluate(self, actions: np.ndarray, policy_probs=None) -> StepOutcome:
        """G for a batch of joint actions ``[T, N]`` (hot path: no range checks)."""
        T = actions.shape[0]
        offsets = self._offsets(T)
        x = np.bincount((actions + offsets).ravel(), minlength=T * self.n_nights)
        x = x.reshape(T, self.n_nights).astype(np.float64)
        G = global_from_attendance(x, self.capacity)
        return StepOutcome(actions=actions, G=G, info=x, policy_probs=policy_probs)

    def difference(self, outcome: StepOutcome) -> np.ndarray:
        """Analytic D_i for every agent of every trial, ``[T, N]``."""
        d = night_differences(outcome.info, self.capacity)
        return np.take_along_axis(d, outcome.actions, axis=-1)

    def _offsets(self, T: int) -> np.ndarray:
        cached = getattr(self, "_offset_cache", None)
        if cached is None or cached.shape[0] != T:
            cached = (np.arange(T, dtype=np.intp) * self.n_nights)[:, None]
            self._offset_cache = cached
        return cached

    @classmethod
    def from_config(cls, cfg, device: str = "cpu") -> "BarDomain":
        return cls(cfg.n_agents, cfg.n_nights, float(cfg.capacity))

    @staticmethod
    def check_config(cfg) -> None:
        approx = cfg.approximator
        if getattr(approx, "default_action", 0) >= cfg.domain.n_nights:
            raise ConfigError(
                "approximator.default_action",
                f"must be a night index in [0, {cfg.domain.n_nights}), got {approx.default_action}",
            )
