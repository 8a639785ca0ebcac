"""Selection quality: does a reward rank a population's members as their merit does?

What CCEA needs from a reward is that, within each population, the members it
scores higher from one episode are the ones that make better teams. For the 2k
candidates of every population (the members and their mutated successors, as in a
generation) this measures the Spearman correlation, per population, between

- fitness: the member's summed reward in one episode of randomly drawn teams, under
  the reward measured (G, D or a D_hat reading), and
- merit: the member's mean team G over ``teams`` further episodes, each with new
  random teams from the same candidates (no reward, no learning),

averaged over the populations of a trial, with a 95% interval from the spread over
populations. Every reward is measured on the same candidates, the same fitness
episode (teams and starts) and the same merit: they share the random streams.
"""
from __future__ import annotations

import copy

import numpy as np
import torch

Z95 = 1.96


def spearman(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Spearman's rho along the last axis (tied values share their mean rank); 0 where
    either side is constant."""
    def ranks(v):
        v = v.double()
        below = (v.unsqueeze(-1) > v.unsqueeze(-2)).double().sum(-1)
        ties = (v.unsqueeze(-1) == v.unsqueeze(-2)).double().sum(-1)
        return below + (ties - 1) / 2

    rx, ry = ranks(x), ranks(y)
    rx, ry = rx - rx.mean(-1, keepdim=True), ry - ry.mean(-1, keepdim=True)
    den = (rx.pow(2).sum(-1) * ry.pow(2).sum(-1)).sqrt()
    return torch.where(den > 0, (rx * ry).sum(-1) / den.clamp(min=1e-300), torch.zeros_like(den))


def merit(learner, pop2: torch.Tensor, teams: int) -> torch.Tensor:
    """Mean team G of each candidate over ``teams`` random-team episodes, ``[R, N, 2k]``."""
    R, N, two_k, _ = pop2.shape
    total = torch.zeros(R, N, two_k, dtype=torch.float64)
    for _ in range(teams):
        perm = torch.argsort(learner._uniform(N, two_k), dim=-1)
        G = learner.team_G(pop2, perm).double()  # [R, B]
        total.scatter_add_(2, perm, G.unsqueeze(1).expand(R, N, two_k))
    return total / teams


def selection_quality(build, rewards: dict, state: dict, teams: int) -> dict[str, np.ndarray]:
    """``selection/<name>`` (mean rho over populations, per trial) and
    ``selection/<name>_ci95`` (half-width) for each reading in ``rewards`` (name ->
    what ``build`` takes to give a fresh learner for it); ``state``: the trained
    learner's full state (with its approximator's arrays)."""
    out = {}
    pop2 = merit_of = None
    for name, over in rewards.items():
        learner = build(over)
        learner.load_full_state(copy.deepcopy(state))
        if learner.approximator is not None and any(k.startswith("approximator/") for k in state):
            learner.approximator.load_state_dict(copy.deepcopy(state))
        cand, _, fitness, _, _, _ = learner.candidates()
        if pop2 is None:
            pop2, merit_of = cand, merit(learner, cand, teams)
        elif not torch.equal(cand, pop2):
            raise RuntimeError("readings drew different candidates: their random streams differ")
        rho = spearman(fitness, merit_of)  # [R, N]
        n = rho.shape[-1]
        out[f"selection/{name}"] = rho.mean(-1).numpy()
        se = rho.std(-1, unbiased=True) / np.sqrt(n) if n > 1 else torch.full_like(rho[..., 0], float("nan"))
        out[f"selection/{name}_ci95"] = (Z95 * se).numpy()
    return out
