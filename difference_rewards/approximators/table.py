"""The tabular approximator of the stateless bar problem (paper Eqs. 4-5, Alg. 2).

Agent i keeps a vector G_hat_i(a), one entry per action, fitted to the broadcast G
by an exponential moving average on the entry of the action it took.
"""
from __future__ import annotations

import numpy as np

from ..ema import ema


class TableApproximator:

    def __init__(self, cfg, domain, n_trials: int):
        self.cfg = cfg
        T, N, K = n_trials, domain.n_agents, domain.n_actions
        self.G_hat = np.zeros((T, N, K), dtype=np.float32)
        self._rows = (np.arange(T * N, dtype=np.intp) * K).reshape(T, N)
        self._last_entry = None

    def observe(self, outcome) -> None:
        """Eq. 4: G_hat_i(a_i) <- (1 - alpha1) G_hat_i(a_i) + alpha1 G."""
        flat = self.G_hat.reshape(-1)
        idx = (self._rows + outcome.actions).ravel()
        target = np.repeat(outcome.G.astype(np.float32), self.G_hat.shape[1])
        new = ema(flat[idx], target, self.cfg.alpha, self.cfg.ema)
        flat[idx] = new
        self._last_entry = new.reshape(outcome.actions.shape)

    def counterfactual(self, outcome) -> np.ndarray:
        """G_hat_i(c) for every agent, ``[T, N]`` (the reading of paper-notes row 2)."""
        mode = self.cfg.counterfactual
        if mode == "default":
            return self.G_hat[:, :, self.cfg.default_action]
        if mode == "taken":
            return self._last_entry
        # "expected": E_{a ~ pi_i} G_hat_i(a) under the agent's current policy.
        probs = outcome.policy_probs()
        return np.einsum("tnk,tnk->tn", probs, self.G_hat)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"approximator/G_hat": self.G_hat}

    def load_state_dict(self, state) -> None:
        self.G_hat[...] = state["approximator/G_hat"]
