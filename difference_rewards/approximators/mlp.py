"""The neural approximator of the rover domain (paper Sec. 3.2, Alg. 3).

Agent i's network G_hat_i(s_i, a_i) maps its 8 sensor values and 2-d move to an
estimate of G_t. Every step it takes one backpropagation step towards the broadcast
G_t, and D_hat_i = G_t - G_hat_i(c_s, c_a) is computed with the updated network.

Parameters live per population member, ``[R, N, k, n_params]`` (``individual``
scope) or per population, ``[R, N, n_params]`` (``population`` scope). During a
generation the CCEA lays them out per team, ``[R, B, N]``, in compute layout
(:class:`~difference_rewards.nets.Layers`) via ``gather``, and ``scatter`` writes
them back.
"""
from __future__ import annotations

import torch

from ..nets import MLPShape, layers_forward, layers_sgd_step, take_rows, to_flat, to_layers


class MLPApproximator:

    def __init__(self, cfg, domain, n_trials: int):
        self.cfg = cfg
        self.shape = MLPShape(domain.obs_dim + domain.act_dim, cfg.hidden, 1)
        self.device, self.dtype = domain.device, domain.dtype
        self.params = None  # per member or per population; set by init()
        self.team = None  # Layers, per team [R, B, N] (or per population) during a generation
        # tensors, not floats: no device sync per step, and a compiled step sees no
        # Python number change between calls (which would recompile it)
        self.sq_err_sum = torch.zeros((), device=self.device, dtype=torch.float64)
        self.sq_err_count = torch.zeros((), device=self.device, dtype=torch.float64)

    @property
    def per_individual(self) -> bool:
        return self.cfg.scope == "individual"

    def init(self, gens, n_rovers: int, k: int) -> None:
        """Initial weights N(0, init_std^2), one stream per trial."""
        shape = (n_rovers, k, self.shape.n_params) if self.per_individual else (n_rovers, self.shape.n_params)
        self.params = torch.stack(
            [torch.randn(*shape, generator=g, device=self.device, dtype=self.dtype) for g in gens]
        ) * self.cfg.init_std

    # -- generation bookkeeping (individual scope) --------------------------------
    def extend(self, parent_index: torch.Tensor) -> None:
        """Successors start from a copy of their parent's network: ``[R, N, k]`` -> 2k."""
        if self.per_individual:
            self.params = torch.cat([self.params, take_rows(self.params, parent_index)], dim=2)

    def gather(self, members: torch.Tensor) -> None:
        """Lay the networks out per team, ``members [R, B, N]``, in compute layout."""
        if self.per_individual:
            self.team = to_layers(self.shape, take_rows(self.params, members.permute(0, 2, 1)).permute(0, 2, 1, 3))
        else:
            self.team = to_layers(self.shape, self.params)

    def scatter(self, members: torch.Tensor) -> None:
        """Write the trained per-team networks back to their members."""
        flat = to_flat(self.shape, self.team)
        if self.per_individual:
            idx = members.permute(0, 2, 1).unsqueeze(-1).expand(-1, -1, -1, self.shape.n_params)
            self.params.scatter_(2, idx, flat.permute(0, 2, 1, 3))
        else:
            self.params = flat
        self.team = None

    def select(self, keep: torch.Tensor) -> None:
        """Keep the survivors' networks: ``keep [R, N, k]`` indices into 2k."""
        if self.per_individual:
            self.params = take_rows(self.params, keep)

    # -- the reward's two calls ---------------------------------------------------
    def observe(self, outcome) -> None:
        """One SGD step of every agent's network towards G_t on (s_i, a_i)."""
        x = torch.cat([outcome.states, outcome.actions], dim=-1)  # [R, B, N, 10]
        self.fit(x, outcome.G.unsqueeze(-1).expand(x.shape[:-1]))

    def fit(self, x: torch.Tensor, target: torch.Tensor) -> None:
        """One SGD step of every agent's network towards ``target [R, B, N]`` on inputs
        ``x [R, B, N, 10]``; the squared error before the step is kept for ``approx_mse``."""
        # population scope: one network per population, gradient averaged over teams
        shared = None if self.per_individual else 1
        pred = layers_sgd_step(self.team, x, target, self.cfg.lr, shared_dim=shared)
        err = pred - target
        self.sq_err_sum += (err * err).sum()
        self.sq_err_count += err.numel()

    def counterfactual(self, outcome) -> torch.Tensor:
        """G_hat_i(c_s, c_a) for every agent, ``[R, B, N]``; c_a is the zero move."""
        L, s = self.team, outcome.states
        if self.cfg.counterfactual_state == "zero":  # x = 0: only the biases act
            y = (torch.tanh(L.b1) * L.W2[0]).sum(-1) + L.b2[..., 0]
            return (y if self.per_individual else y.unsqueeze(1)).expand(s.shape[:-1])
        if not self.per_individual:
            L = type(L)(L.W1.unsqueeze(2), L.b1.unsqueeze(1), L.W2.unsqueeze(2), L.b2.unsqueeze(1))
        return layers_forward(L, s, out_tanh=False, n_inputs=s.shape[-1]).squeeze(-1)

    def predict(self, outcome) -> torch.Tensor:
        """G_hat_i(s_i, a_i) for every agent, ``[R, B, N]``, with the networks as they are now."""
        return self.predict_inputs(torch.cat([outcome.states, outcome.actions], dim=-1))

    def predict_inputs(self, x: torch.Tensor) -> torch.Tensor:
        """The networks' outputs on inputs ``x [R, B, N, 10]``, ``[R, B, N]``."""
        L = self.team
        if not self.per_individual:
            L = type(L)(L.W1.unsqueeze(2), L.b1.unsqueeze(1), L.W2.unsqueeze(2), L.b2.unsqueeze(1))
        return layers_forward(L, x, out_tanh=False).squeeze(-1)

    def take_mse(self) -> float:
        """Mean squared error of the predictions (before each step) since the last call."""
        mse = float(self.sq_err_sum) / max(float(self.sq_err_count), 1.0)
        self.sq_err_sum.zero_()
        self.sq_err_count.zero_()
        return mse

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"approximator/params": self.params}

    def load_state_dict(self, state) -> None:
        params = torch.as_tensor(state["approximator/params"], device=self.device, dtype=self.dtype)
        if self.params is not None and params.shape != self.params.shape:
            raise ValueError(f"approximator state has shape {tuple(params.shape)}, this approximator's is "
                             f"{tuple(self.params.shape)} (a state of another config?)")
        self.params = params
