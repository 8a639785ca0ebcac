"""Typed config schemas of the reward options (``conf/reward/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass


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
