"""Typed config schemas of the learner options (``conf/learner/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass

from .. import checks

EXPLORATION = ("epsilon_greedy", "softmax")


@dataclass
class LearnerConfig:
    name: str = "?"

    def validate(self, prefix: str = "learner") -> None:
        pass


@dataclass
class ValueTableConfig(LearnerConfig):
    """Stateless value-table RL, one table V_i(a) per agent (paper Alg. 2, Eq. 6).

    ``ema``: ``eq`` is Eq. 6, V <- (1-alpha) V + alpha r; ``algorithm2`` is the
    printed Algorithm 2 form, V <- alpha V + (1-alpha) r (paper-notes row 1).
    ``tie_break``: tables start at 0 plus a uniform jitter in [0, tie_break), so the
    first greedy choices are broken at random instead of all agents taking action 0;
    0 gives the literal all-zero start.
    """

    name: str = "value_table"
    steps: int = 500_000
    alpha: float = 0.1
    ema: str = "eq"
    exploration: str = "epsilon_greedy"
    epsilon: float = 0.05
    temperature: float = 0.1
    tie_break: float = 1e-6

    def validate(self, prefix: str = "learner") -> None:
        checks.positive(f"{prefix}.steps", self.steps)
        checks.rate(f"{prefix}.alpha", self.alpha)
        checks.one_of(f"{prefix}.ema", self.ema, ("eq", "algorithm2"))
        checks.one_of(f"{prefix}.exploration", self.exploration, EXPLORATION)
        checks.probability(f"{prefix}.epsilon", self.epsilon)
        checks.positive(f"{prefix}.temperature", self.temperature)
        checks.non_negative(f"{prefix}.tie_break", self.tie_break)
