"""The rewards: ``global`` (G), ``difference`` (analytic D), ``dpp`` (D++),
``approx_difference`` (the paper's D_hat), ``learned_difference``. Each is a callable
StepOutcome -> per-agent rewards broadcastable to ``[..., N]`` (numpy or torch, as the
domain's). ``episode`` gives the episode-level reward where a domain aggregates G over
an episode by max (rover, paper-notes row 7), and always for an ``episodic`` reward."""
from __future__ import annotations

import numpy as np


class GlobalReward:
    """r_i = G: the broadcast system evaluation."""

    def __init__(self, cfg, domain, approximator=None):
        pass

    def __call__(self, outcome):
        return outcome.G[..., None]

    def episode(self, domain, trajectory, pois):
        return domain.episode_global(trajectory, pois)[..., None]


class DifferenceReward:
    """r_i = D_i = G(z) - G(z without i), from the domain's analytic counterfactual."""

    def __init__(self, cfg, domain, approximator=None):
        self.domain = domain

    def __call__(self, outcome):
        return self.domain.difference(outcome)

    def episode(self, domain, trajectory, pois):
        return domain.episode_difference(trajectory, pois)


class DppReward:
    """r_i = D++_i of the episode (the domain's ``episode_dpp``): an episode-level
    reward, as D++'s choice between D and its partners is made on the episode's
    values; a step's own reward is 0 (``episodic``: the learner asks for ``episode``).
    With no partner to add it is D."""

    def __init__(self, cfg, domain, approximator=None):
        self.cfg, self.domain = cfg, domain
        # no partner to add (coupling 1): D++ is D, so it runs as D does, step by step
        # and in the fused kernel, and its runs are D's, bit for bit
        self.episodic = cfg.copies(domain.cfg.coupling) > 0

    def __call__(self, outcome):
        return 0.0 if self.episodic else self.domain.difference(outcome)

    def episode(self, domain, trajectory, pois):
        return domain.episode_dpp(trajectory, pois, self.cfg.partners, self.cfg.escalation)


class LearnedDifferenceReward:
    """r_i = G_hat(x) - G_hat(x without i) under the domain's joint model (which says
    whether the model is fitted to this step before or after); G itself while the
    model warms up (its first ``warmup`` fits: counted by the model, so a resumed run
    or a measure on a trained state does not warm up again)."""

    def __init__(self, cfg, domain, approximator):
        self.model = approximator

    def __call__(self, outcome):
        if self.model.updates < self.model.cfg.warmup:
            self.model.fit(outcome)
            g = outcome.G[..., None]
            return np.broadcast_to(g, outcome.actions.shape) if isinstance(g, np.ndarray) else g
        return self.model.reward(outcome)


class ApproxDifferenceReward:
    """r_i = D_hat_i = G - G_hat_i(c) (Eq. 3/5), after G_hat_i is fitted to this step's G."""

    def __init__(self, cfg, domain, approximator):
        self.approximator = approximator

    def __call__(self, outcome):
        a = self.approximator
        cfg = a.cfg
        local = getattr(cfg, "signal", "broadcast") == "local"
        if getattr(cfg, "subtract", "after") == "before":  # both terms from the network before the update
            cf = a.counterfactual(outcome)
            first = a.predict(outcome) if local else outcome.G[..., None]
            a.observe(outcome)
            return first - cf
        a.observe(outcome)
        first = a.predict(outcome) if local else outcome.G[..., None]
        return first - a.counterfactual(outcome)
