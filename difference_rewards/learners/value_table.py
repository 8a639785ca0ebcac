"""Stateless value-table reinforcement learning (paper Algorithm 2, Eq. 6).

Every agent of every batched trial keeps a value vector V_i(a). One step, for all
agents and trials at once:
  1. choose a_i: epsilon-greedy (or softmax) on V_i;
  2. the domain evaluates G of the joint action;
  3. the reward turns the outcome into r_i (G, D or D_hat);
  4. V_i(a_i) <- (1 - alpha2) V_i(a_i) + alpha2 r_i.
The only Python loop inside a step runs over trials, to draw each trial's random
numbers from its own stream, so a trial gives the same result alone or batched.

Speed note: numpy's argmax over a short last axis costs about 3 ns per entry and
dominated the step. So the learner keeps, beside V, an order-preserving int64 key
per entry (the float's bits made sortable, shifted up, with 255 - action in the
low byte), laid out [T, K, N]. A max-reduce over the action axis is then one SIMD
pass, and its low byte gives exactly argmax (ties to the lowest action). Only the
N entries updated each step have their keys rewritten.
"""
from __future__ import annotations

import json
from typing import Callable

import numpy as np

from ..ema import ema
from ..fused.bar import fused_or_reason
from ..options import ConfigError

KERNEL_REWARDS = ("global", "difference", "approx_difference")  # the rewards fused/bar_steps.c computes


def order_keys(values: np.ndarray, actions) -> np.ndarray:
    """int64 keys whose order is (value, then lower action first); float32 values."""
    i = values.view(np.int32).astype(np.int64)
    sortable = i ^ ((i >> 31) & 0x7FFFFFFF)  # negative floats: flip magnitude bits
    return (sortable << 8) | (255 - np.asarray(actions, dtype=np.int64))


class ValueTableLearner:
    RNG_BLOCK = 64

    @classmethod
    def memory_bytes(cls, cfg) -> int:
        """A lower bound of the arrays a job of ``cfg`` (a Config) holds at once:
        per trial, agent and action the values, their sort keys, the policy and the
        private table; per agent the uniforms of a block and the step's indices."""
        T, N, K = cfg.trials, cfg.domain.n_agents, cfg.domain.n_nights
        return T * N * (28 * K + 4 * cls.RNG_BLOCK + 48)

    @staticmethod
    def check_config(cfg) -> None:
        """Refuse, before any record, what the action keys cannot hold."""
        if cfg.domain.n_nights > 256:
            raise ConfigError("domain.n_nights", f"learner value_table supports at most 256 actions, got {cfg.domain.n_nights}")
        if cfg.learner.engine == "fused" and cfg.learner.exploration != "epsilon_greedy":
            raise ConfigError("learner.engine", f"learner.engine=fused cannot run with learner.exploration="
                              f"{cfg.learner.exploration}; use auto or eager")
        if cfg.learner.engine == "fused" and cfg.reward.name not in KERNEL_REWARDS:
            raise ConfigError("learner.engine", f"learner.engine=fused cannot run with reward={cfg.reward.name} "
                              f"(not in the kernel); use auto or eager")

    def __init__(self, cfg, domain, reward, seeds: list[int], device: str = "cpu", approximator=None):
        self.cfg, self.domain, self.reward = cfg, domain, reward
        self.approximate = approximator is not None  # the reward is D_hat
        self.fit_metrics = getattr(approximator, "fit_metrics", None)  # a joint model's fit, logged with D_hat_error
        T, N, K = len(seeds), domain.n_agents, domain.n_actions
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.V = np.zeros((T, N, K), dtype=np.float32)
        if cfg.tie_break > 0:
            for j, rng in enumerate(self.rngs):
                self.V[j] = rng.random((N, K), dtype=np.float32) * np.float32(cfg.tie_break)
        if K > 256:
            raise ValueError(f"value_table supports at most 256 actions, got {K}")
        self._rows = (np.arange(T * N, dtype=np.intp) * K).reshape(T, N)
        self._key_rows = (np.arange(T)[:, None] * K * N + np.arange(N)[None, :]).astype(np.intp)
        self._keys = np.ascontiguousarray(order_keys(self.V, np.arange(K)).transpose(0, 2, 1))
        # Uniforms are drawn RNG_BLOCK steps at a time per trial (one call per trial
        # per block, not per step); the block size is fixed, so a trial's stream is
        # the same whatever the batch.
        self._u = np.empty((T, self.RNG_BLOCK, N), dtype=np.float32)
        self.step = 0
        self._keys_stale = False
        self._greedy = None  # the fused kernel's greedy actions [T, N], kept current by it
        # runs of steps in C where supported; this numpy code is the reference
        self.fused, self.engine = fused_or_reason(self, cfg.engine)

    @property
    def budget(self) -> int:
        return self.cfg.steps

    @property
    def steps_done(self) -> int:
        """The steps run so far: what a checkpoint's step counts."""
        return self.step

    @property
    def rewarded_steps(self) -> int:
        """The steps whose rewards the agents learn from in the whole budget."""
        return self.budget

    # -- acting ------------------------------------------------------------------
    def greedy_actions(self) -> np.ndarray:
        """argmax_a V_i(a) for every agent, ``[T, N]`` (ties: the lowest action)."""
        if self._keys_stale:  # the fused kernel updated V
            self._keys[...] = order_keys(self.V, np.arange(self.V.shape[-1])).transpose(0, 2, 1)
            self._keys_stale = False
        return 255 - (self._keys.max(axis=1) & 0xFF)

    def act(self, u: np.ndarray):
        """Actions from uniforms ``u`` ``[T, N]``; returns (actions, greedy or None)."""
        cfg, K = self.cfg, self.V.shape[-1]
        if cfg.exploration == "softmax":
            z = (self.V - self.V.max(axis=-1, keepdims=True)) / np.float32(cfg.temperature)
            cdf = np.cumsum(np.exp(z), axis=-1)
            a = (cdf < u[..., None] * cdf[..., -1:]).sum(axis=-1)
            return np.minimum(a, K - 1), None
        greedy = self.greedy_actions()
        if cfg.epsilon <= 0:
            return greedy, greedy
        # One uniform per agent decides both: explore when u < eps, and then
        # u / eps is itself uniform on [0, 1) and picks the random action.
        explore = u < cfg.epsilon
        random_a = np.minimum((u * np.float32(K / cfg.epsilon)).astype(np.intp), K - 1)
        return np.where(explore, random_a, greedy), greedy

    def policy_probs(self, greedy) -> np.ndarray:
        """Each agent's current action distribution ``[T, N, K]``."""
        cfg, K = self.cfg, self.V.shape[-1]
        if cfg.exploration == "softmax":
            z = (self.V - self.V.max(axis=-1, keepdims=True)) / np.float32(cfg.temperature)
            p = np.exp(z)
            return p / p.sum(axis=-1, keepdims=True)
        p = np.full(self.V.shape, cfg.epsilon / K, dtype=np.float32)
        np.put_along_axis(p, greedy[..., None], (1 - cfg.epsilon) + cfg.epsilon / K, axis=-1)
        return p

    # -- learning ----------------------------------------------------------------
    def train_step(self):
        """One joint step of every trial; returns (outcome, rewards)."""
        pos = self.step % self.RNG_BLOCK
        if pos == 0:
            for j, rng in enumerate(self.rngs):
                rng.random(out=self._u[j], dtype=np.float32)
        actions, greedy = self.act(self._u[:, pos])
        outcome = self.domain.evaluate(
            actions, policy_probs=lambda: self.policy_probs(greedy if greedy is not None else self.greedy_actions())
        )
        r = self.reward(outcome)
        flat = self.V.reshape(-1)
        idx = (self._rows + actions).ravel()
        new = ema(flat[idx].reshape(actions.shape), r.astype(np.float32), self.cfg.alpha, self.cfg.ema).ravel()
        flat[idx] = new
        self._keys.reshape(-1)[(self._key_rows + actions * self.V.shape[1]).ravel()] = order_keys(new, actions.ravel())
        self.step += 1
        return outcome, r

    def train_steps(self, n: int, window: np.ndarray):
        """``n`` steps (within one uniform block) in the fused kernel, adding each step's
        G to ``window``; returns the last step's (G, actions, rewards)."""
        pos = self.step % self.RNG_BLOCK
        if pos == 0:
            for j, rng in enumerate(self.rngs):
                self.fused.fill(rng, self._u[j])  # the same numbers as rng.random, drawn in C
        if self._greedy is None:
            self._greedy = self.greedy_actions().astype(np.int32)
        last = self.fused.steps(pos, n, self._greedy, window)
        self._keys_stale = True
        self.step += n
        return last

    def run(self, steps: int, log_every: int, on_log: Callable[[int, dict], None], progress=None,
            on_checkpoint=None):
        """Train for ``steps`` steps, calling ``on_log(step, metrics)`` every ``log_every``.

        Metrics are per trial (arrays ``[T]``): ``G`` is the mean G over the steps
        since the last log (exploration included); ``G_greedy`` is G of the joint
        greedy action now; ``D_hat_error`` is mean |D_hat_i - D_i| at this step.
        """
        T = self.V.shape[0]
        window = np.zeros(T)  # checkpoints fall on logged steps, where this is empty
        count = 0
        while self.step < steps:
            if self.fused is not None:  # up to the next log, block end or budget
                n = min(log_every - self.step % log_every, self.RNG_BLOCK - self.step % self.RNG_BLOCK,
                        steps - self.step)
                g_last, actions, r = self.train_steps(n, window)
                count += n
                if self.step % log_every == 0 or self.step == steps:
                    outcome = self.domain.evaluate(actions)  # the last step's, for D_hat_error
                    outcome.G = g_last
            else:
                outcome, r = self.train_step()
                window += outcome.G
                count += 1
            if self.step % log_every == 0 or self.step == steps:
                metrics = {"G": window / count, "G_greedy": self.domain.evaluate(self.greedy_actions()).G}
                if self.approximate:
                    d = self.domain.difference(outcome)
                    metrics["D_hat_error"] = np.abs(r - d).mean(axis=-1)
                    if self.fit_metrics is not None:
                        metrics["D_hat_sign_agreement"] = (np.sign(r) == np.sign(d)).mean(axis=-1)
                        metrics.update(self.fit_metrics())
                on_log(self.step, metrics)
                if progress is not None:
                    progress.update(count)
                window[:] = 0
                count = 0
                every = self.cfg.checkpoint_every
                if on_checkpoint is not None and every and self.step % every == 0 and self.step < steps:
                    on_checkpoint(self.step, self.state_dict())

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"learner/V": self.V, "learner/step": np.array(self.step)}

    def full_state(self) -> dict[str, np.ndarray]:
        """Everything a restarted job needs to continue exactly: tables, step, every
        trial's RNG state and the block of uniforms already drawn."""
        states = [rng.bit_generator.state for rng in self.rngs]
        return {
            **self.state_dict(),
            "learner/u_block": self._u,
            "learner/rng_states": np.array(json.dumps(states)),
        }

    def load_full_state(self, state: dict[str, np.ndarray]) -> None:
        self.load_values(state["learner/V"], int(state["learner/step"]))
        self._u[...] = state["learner/u_block"]
        for rng, st in zip(self.rngs, json.loads(str(state["learner/rng_states"]))):
            rng.bit_generator.state = st

    def load_values(self, V: np.ndarray, step: int | None = None) -> None:
        """Replace the value tables (and rebuild the greedy keys from them)."""
        if V.shape != self.V.shape:
            raise ValueError(f"value tables of shape {V.shape} do not fit {self.V.shape}")
        self.V[...] = V
        self._greedy = None
        K = V.shape[-1]
        self._keys[...] = order_keys(self.V, np.arange(K)).transpose(0, 2, 1)
        if step is not None:
            self.step = int(step)
