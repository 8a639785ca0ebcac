"""Typed config schemas of the reward options (``conf/reward/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..options import checks


@dataclass
class RewardConfig:
    name: str = "?"

    def validate(self, prefix: str = "reward") -> None:
        pass


@dataclass
class GlobalRewardConfig(RewardConfig):
    """G: every agent receives the broadcast system evaluation."""

    name: str = "global"


@dataclass
class DifferenceRewardConfig(RewardConfig):
    """D_i = G(z) - G(z without agent i), computed analytically by the domain."""

    name: str = "difference"


@dataclass
class ApproxDifferenceRewardConfig(RewardConfig):
    """D_hat_i = G - G_hat_i(c): the paper's local approximation (Eqs. 3 and 5)."""

    name: str = "approx_difference"


@dataclass
class DppRewardConfig(RewardConfig):
    """D++ (Rahmattalabi, Chung, Colby and Tumer, IROS 2016): D_i, or where copies of
    agent i added as counterfactual partners raise G, (G(z + n copies) - G(z)) / n.

    ``partners``: the most copies (``None``: coupling - 1, the D++ paper's);
    ``escalation``: D++'s choice between D and 1..partners copies (paper-notes,
    "D++"); ``false`` gives D++ with ``partners`` copies itself."""

    name: str = "dpp"
    partners: Optional[int] = None
    escalation: bool = True

    def validate(self, prefix: str = "reward") -> None:
        if self.partners is not None:
            checks.positive(f"{prefix}.partners", self.partners)

    def copies(self, coupling: int) -> int:
        """The most partners added at ``domain.coupling``; 0 (coupling 1, unset): D++ is D."""
        return coupling - 1 if self.partners is None else self.partners


@dataclass
class LearnedDifferenceRewardConfig(RewardConfig):
    """D_i = G_hat(x) - G_hat(x without agent i) under a learned model of G over the
    joint state (Proper and Tumer, AAMAS 2012), with the domain's ``approximator=joint_<domain>``."""

    name: str = "learned_difference"


@dataclass
class FitnessCriticRewardConfig(RewardConfig):
    """A fitness critic: each agent's fitness is its own estimate of G (beyond the paper).

    After Rockefeller et al., "Multi-level fitness critics for cooperative coevolution",
    AAMAS 2020: each agent's fitness is
    its approximator's estimate of the episode's G over its own (s_t, a_t), aggregated
    over the episode by ``aggregate`` (``max``, the critics paper's, or ``mean``); the
    approximator is fitted after each episode to that episode's mean G_t, from every
    step's (s_t, a_t). Built only from the agent's own states, actions and the
    broadcast G, like D_hat."""

    name: str = "fitness_critic"
    aggregate: str = "max"

    def validate(self, prefix: str = "reward") -> None:
        checks.one_of(f"{prefix}.aggregate", self.aggregate, ("max", "mean"))
