"""The neural approximator of the rover domain (paper Sec. 3.2, Alg. 3).

Agent i's network G_hat_i(s_i, a_i) maps its 8 sensor values and 2-d move to an
estimate of G_t. Every step it takes one backpropagation step towards the broadcast
G_t, and D_hat_i = G_t - G_hat_i(c_s, c_a) is computed with the updated network.

Parameters live per population member, ``[R, N, k, n_params]`` (``individual``
scope) or per population, ``[R, N, n_params]`` (``population`` scope). During a
generation the CCEA lays them out per team, ``[R, B, N, n_params]``, via
``gather`` and writes them back via ``scatter``.
"""
from __future__ import annotations

import torch

from ..nets import MLPShape, forward, sgd_step


class MLPApproximator:
    domains = ("rover",)

    def __init__(self, cfg, domain, n_trials: int):
        self.cfg = cfg
        self.shape = MLPShape(domain.obs_dim + domain.act_dim, cfg.hidden, 1)
        self.device, self.dtype = domain.device, domain.dtype
        self.params = None  # per member or per population; set by init()
        self.team_params = None  # [R, B, N, P] during a generation (individual scope)
        self.sq_err_sum = torch.zeros((), device=self.device, dtype=torch.float64)
        self.sq_err_count = 0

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
            idx = parent_index.unsqueeze(-1).expand(-1, -1, -1, self.shape.n_params)
            self.params = torch.cat([self.params, torch.gather(self.params, 2, idx)], dim=2)

    def gather(self, members: torch.Tensor) -> None:
        """Lay the networks out per team: ``members [R, B, N]`` -> team_params."""
        if self.per_individual:
            idx = members.permute(0, 2, 1).unsqueeze(-1).expand(-1, -1, -1, self.shape.n_params)
            self.team_params = torch.gather(self.params, 2, idx).permute(0, 2, 1, 3).contiguous()

    def scatter(self, members: torch.Tensor) -> None:
        """Write the per-team networks back to their members."""
        if self.per_individual:
            idx = members.permute(0, 2, 1).unsqueeze(-1).expand(-1, -1, -1, self.shape.n_params)
            self.params.scatter_(2, idx, self.team_params.permute(0, 2, 1, 3))

    def select(self, keep: torch.Tensor) -> None:
        """Keep the survivors' networks: ``keep [R, N, k]`` indices into 2k."""
        if self.per_individual:
            idx = keep.unsqueeze(-1).expand(-1, -1, -1, self.shape.n_params)
            self.params = torch.gather(self.params, 2, idx)

    # -- the reward's two calls ---------------------------------------------------
    def observe(self, outcome) -> None:
        """One SGD step of every agent's network towards G_t on (s_i, a_i)."""
        x = torch.cat([outcome.states, outcome.actions], dim=-1)  # [R, B, N, 10]
        target = outcome.G.unsqueeze(-1).expand(x.shape[:-1])
        if self.per_individual:
            pred = sgd_step(self.shape, self.team_params, x, target, self.cfg.lr)
        else:  # one network per population, its gradient averaged over the B teams
            pred = sgd_step(self.shape, self.params, x, target, self.cfg.lr, reduce_dims=(1,))
        err = (pred - target).detach()
        self.sq_err_sum += (err * err).sum()  # a tensor: no device sync per step
        self.sq_err_count += err.numel()

    def counterfactual(self, outcome) -> torch.Tensor:
        """G_hat_i(c_s, c_a) for every agent, ``[R, B, N]``; c_a is the zero move."""
        s = outcome.states
        c_s = torch.zeros_like(s) if self.cfg.counterfactual_state == "zero" else s
        x = torch.cat([c_s, torch.zeros_like(outcome.actions)], dim=-1)
        params = self.team_params if self.per_individual else self.params.unsqueeze(1)
        return forward(self.shape, params, x, out_tanh=False).squeeze(-1)

    def take_mse(self) -> float:
        """Mean squared error of the predictions (before each step) since the last call."""
        mse = float(self.sq_err_sum) / max(self.sq_err_count, 1)
        self.sq_err_sum.zero_()
        self.sq_err_count = 0
        return mse

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"approximator/params": self.params}
