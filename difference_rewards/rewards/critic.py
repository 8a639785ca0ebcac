"""A fitness critic (beyond the paper; issue 17): an agent's fitness is its own
approximator's estimate of the episode's G, read along its own trajectory.

After Rockefeller et al., "Multi-level fitness critics for cooperative coevolution"
(AAMAS 2020): where D_hat subtracts a counterfactual estimate from the broadcast G at
every step, a critic C_i(s, a) is fitted to the team's episode evaluation from each
(s_t, a_t) the agent visited, and the agent is scored by max_t C_i(s_t, a_t) (or the
mean). The score comes from the critic as it was before this episode; then the critic
takes one SGD step per step of the episode towards the episode's mean G_t (the mean,
not the sum, keeps the targets on G_t's scale, which the learning rate was set for;
with ``domain.aggregate=max``, the episode's G).
"""
from __future__ import annotations

import torch


class FitnessCriticReward:
    """No per-step signal; :meth:`finish` gives the episode's fitness."""

    def __init__(self, cfg, domain, approximator):
        self.cfg, self.approximator = cfg, approximator
        self.inputs: list[torch.Tensor] = []

    def __call__(self, outcome):
        self.inputs.append(torch.cat([outcome.states, outcome.actions], dim=-1))  # [R, B, N, 10]
        return torch.zeros_like(outcome.G).unsqueeze(-1)

    def finish(self, G_episode: torch.Tensor) -> torch.Tensor:
        """Fitness ``[R, B, N]`` of every agent from its critic, then the critics' fit
        towards each team's episode evaluation ``G_episode [R, B]`` (the mean G_t, or
        the episode's G where the domain aggregates by max)."""
        a, inputs = self.approximator, self.inputs
        self.inputs = []
        scores = torch.stack([a.predict_inputs(x) for x in inputs])  # [T, R, B, N]
        fitness = scores.amax(0) if self.cfg.aggregate == "max" else scores.mean(0)
        target = G_episode.unsqueeze(-1).expand(fitness.shape)
        for x in inputs:
            a.fit(x, target)
        return fitness
