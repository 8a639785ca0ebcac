"""A learned model of G over the joint state, for the learned difference evaluation.

After Proper and Tumer, "Modeling Difference Rewards for Multiagent Learning" (AAMAS
2012): where the paper's D_hat has each agent model G from its own state and action,
here one model G_hat(x) of the system evaluation over the joint state is fitted from
the trials' own (x, G) pairs, and each agent's reward is its counterfactual difference
under the model, D_i = G_hat(x) - G_hat(x without agent i). Nothing of G's form is
used: the model sees the attendance and the value G took.

The bar: x is the nights' attendance ``[T, K]``; one two-layer tanh network per trial
(parameters ``[T, ...]``), trained online every step by Adam on the squared error of
that step's (x, G) and a minibatch replayed from earlier steps. The targets are
standardized by a running mean and variance, the inputs by the mean attendance
N / K. Agents on one night share a counterfactual, so a step costs K + 1 forward
passes per trial, whatever N.
"""
from __future__ import annotations

import json

import numpy as np


def night_differences(predict, x: np.ndarray, remove: bool, default: int) -> np.ndarray:
    """``G_hat(x) - G_hat(x')`` for one agent of each night, ``[T, ..., K]``: ``x'`` is the
    attendance ``x [T, ..., K]`` with one agent of night k gone (``remove``) or moved to
    night ``default``; ``predict`` maps attendances ``[T, M, K]`` to ``[T, M]``."""
    T, K = x.shape[0], x.shape[-1]
    moved = x[..., None, :] - np.eye(K)  # [T, ..., K, K]: one agent of night k gone
    if not remove:
        moved[..., default] += 1.0
    both = np.concatenate([x[..., None, :], moved], axis=-2)  # [T, ..., 1 + K, K]
    g = predict(both.reshape(T, -1, K)).reshape(both.shape[:-1])
    return g[..., :1] - g[..., 1:]


def counterfactual_differences(predict, x: np.ndarray, actions: np.ndarray, remove: bool, default: int) -> np.ndarray:
    """``G_hat(x) - G_hat(x_i')`` for every agent ``[T, N]`` (:func:`night_differences` of
    the agent's night: agents on one night share it), ``x [T, K]``, ``actions [T, N]``."""
    return np.take_along_axis(night_differences(predict, x, remove, default), actions.astype(np.intp), axis=-1)


class JointModel:
    """G_hat(x) per trial, fitted online; ``reward`` fits it to this step, then gives
    the step's differences from it (the logged fit predicts each step before it is fitted)."""

    private = False  # one model per trial, not per agent

    def __init__(self, cfg, domain, n_trials: int):
        self.cfg = cfg
        T, K, H = n_trials, domain.n_nights, cfg.hidden
        rng = np.random.default_rng(cfg.init_seed)
        self.x_scale = domain.n_agents / K
        self.W1 = (rng.standard_normal((T, K, H)) / np.sqrt(K)).astype(np.float64)
        self.b1 = np.zeros((T, H))
        self.W2 = (rng.standard_normal((T, H)) / np.sqrt(H)).astype(np.float64)
        self.b2 = np.zeros(T)
        self._adam = {k: (np.zeros_like(v), np.zeros_like(v)) for k, v in self._params().items()}
        self.updates = 0
        self.mean, self.var = np.zeros(T), np.ones(T)  # of G: the targets' running standardization
        self.replay_x = np.zeros((T, cfg.replay, K))
        self.replay_g = np.zeros((T, cfg.replay))
        self.filled = 0
        self.rng = np.random.default_rng(cfg.init_seed + 1)
        self.sq_err = np.zeros(T)  # held-out error: each step's samples, predicted before they are fitted
        self.g_var = np.zeros(T)

    def _params(self) -> dict[str, np.ndarray]:
        return {"W1": self.W1, "b1": self.b1, "W2": self.W2, "b2": self.b2}

    def _hidden(self, x: np.ndarray) -> np.ndarray:
        return np.tanh(np.einsum("tmk,tkh->tmh", x / self.x_scale, self.W1) + self.b1[:, None, :])

    def predict(self, x: np.ndarray) -> np.ndarray:
        """G_hat of attendances ``[T, M, K]`` -> ``[T, M]``, in G's units."""
        z = np.einsum("tmh,th->tm", self._hidden(x), self.W2) + self.b2[:, None]
        return z * np.sqrt(self.var)[:, None] + self.mean[:, None]

    def reward(self, outcome) -> np.ndarray:
        self.fit(outcome)
        return self.difference(outcome)

    def fit(self, outcome) -> None:
        """One Adam step towards this step's G and a replayed minibatch."""
        cfg, x, g = self.cfg, outcome.info, np.asarray(outcome.G, dtype=np.float64)
        err = self.predict(x[:, None, :])[:, 0] - g
        self.sq_err += cfg.fit_rate * (err ** 2 - self.sq_err)
        rate = cfg.fit_rate
        self.mean += rate * (g - self.mean)
        self.var += rate * ((g - self.mean) ** 2 - self.var)
        self.var = np.maximum(self.var, 1e-12)
        self.g_var += rate * ((g - self.mean) ** 2 - self.g_var)
        slot = self.filled % cfg.replay
        self.replay_x[:, slot], self.replay_g[:, slot] = x, g
        self.filled += 1
        n = min(self.filled, cfg.replay)
        pick = self.rng.integers(0, n, size=cfg.batch)
        xb = np.concatenate([x[:, None, :], self.replay_x[:, pick]], axis=1)  # [T, 1 + B, K]
        yb = np.concatenate([g[:, None], self.replay_g[:, pick]], axis=1)
        self._adam_step(xb, (yb - self.mean[:, None]) / np.sqrt(self.var)[:, None])

    def _adam_step(self, x: np.ndarray, y: np.ndarray) -> None:
        h = self._hidden(x)  # [T, M, H]
        z = np.einsum("tmh,th->tm", h, self.W2) + self.b2[:, None]
        dz = 2.0 * (z - y) / y.shape[1]  # d mean squared error / dz
        grads = {"W2": np.einsum("tm,tmh->th", dz, h), "b2": dz.sum(1)}
        dpre = dz[:, :, None] * self.W2[:, None, :] * (1.0 - h ** 2)
        grads["W1"] = np.einsum("tmk,tmh->tkh", x / self.x_scale, dpre)
        grads["b1"] = dpre.sum(1)
        self.updates += 1
        b1, b2, eps, lr = 0.9, 0.999, 1e-8, self.cfg.lr
        for name, p in self._params().items():
            m, v = self._adam[name]
            m += (1 - b1) * (grads[name] - m)
            v += (1 - b2) * (grads[name] ** 2 - v)
            p -= lr * (m / (1 - b1 ** self.updates)) / (np.sqrt(v / (1 - b2 ** self.updates)) + eps)

    def difference(self, outcome) -> np.ndarray:
        """Each agent's counterfactual difference under the model, ``[T, N]``."""
        cfg = self.cfg
        return counterfactual_differences(self.predict, outcome.info, outcome.actions,
                                          cfg.counterfactual == "remove", cfg.default_action)

    def fit_metrics(self) -> dict[str, np.ndarray]:
        """The model's held-out fit per trial, running over recent steps: ``model_mse``
        and ``model_r2`` = 1 - MSE / Var(G) (NaN while G has not varied)."""
        flat = self.g_var <= 1e-12 * (1.0 + self.mean ** 2)  # G has not varied: R^2 is undefined
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = np.where(flat, np.nan, 1.0 - self.sq_err / self.g_var)
        return {"model_mse": self.sq_err.copy(), "model_r2": r2}

    def state_dict(self) -> dict[str, np.ndarray]:
        state = {f"approximator/{k}": v for k, v in self._params().items()}
        state.update({f"approximator/adam_{k}_{i}": mv[i] for k, mv in self._adam.items() for i in (0, 1)})
        state.update({"approximator/mean": self.mean, "approximator/var": self.var, "approximator/sq_err": self.sq_err,
                      "approximator/g_var": self.g_var, "approximator/replay_x": self.replay_x,
                      "approximator/replay_g": self.replay_g,
                      "approximator/counts": np.array([self.filled, self.updates]),
                      "approximator/rng": np.array(json.dumps(self.rng.bit_generator.state))})
        return state

    def load_state_dict(self, state) -> None:
        for k, p in self._params().items():
            p[...] = state[f"approximator/{k}"]
        for k, mv in self._adam.items():
            for i in (0, 1):
                mv[i][...] = state[f"approximator/adam_{k}_{i}"]
        for k in ("mean", "var", "sq_err", "g_var", "replay_x", "replay_g"):
            getattr(self, k)[...] = state[f"approximator/{k}"]
        filled, updates = (int(c) for c in state["approximator/counts"])
        if filled < 0 or updates < 0 or updates > filled:
            raise ValueError(f"approximator/counts says {filled} samples seen and {updates} fits; "
                             f"neither can be negative, nor the fits more than the samples")
        self.filled, self.updates = filled, updates
        self.rng.bit_generator.state = json.loads(str(state["approximator/rng"]))
