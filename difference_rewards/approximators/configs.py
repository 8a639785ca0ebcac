"""Typed config schemas of the approximator options (``conf/approximator/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass

from .. import checks

EMA_FORMS = ("eq", "algorithm2")
BAR_COUNTERFACTUALS = ("default", "taken", "expected")


@dataclass
class ApproximatorConfig:
    name: str = "?"

    def validate(self, prefix: str = "approximator") -> None:
        pass


@dataclass
class NoApproximatorConfig(ApproximatorConfig):
    """No private approximator (rewards G and D do not need one)."""

    name: str = "none"


@dataclass
class TableApproximatorConfig(ApproximatorConfig):
    """Each agent's private vector G_hat_i(a), one entry per action (paper Eqs. 4-5).

    ``ema``: ``eq`` is Eq. 4, x <- (1-alpha) x + alpha G; ``algorithm2`` is the form
    printed in Algorithm 2, x <- alpha x + (1-alpha) G (paper-notes row 1).
    ``counterfactual``: which entry D_hat subtracts (paper-notes row 2): ``default``
    is G_hat_i(c) with c = ``default_action`` (Eq. 5), ``taken`` is the entry of the
    action taken (Algorithm 2), ``expected`` is the mean of G_hat_i under the agent's
    own current policy.
    """

    name: str = "table"
    alpha: float = 0.1
    ema: str = "eq"
    counterfactual: str = "default"
    default_action: int = 0

    def validate(self, prefix: str = "approximator") -> None:
        checks.rate(f"{prefix}.alpha", self.alpha)
        checks.one_of(f"{prefix}.ema", self.ema, EMA_FORMS)
        checks.one_of(f"{prefix}.counterfactual", self.counterfactual, BAR_COUNTERFACTUALS)
        checks.non_negative(f"{prefix}.default_action", self.default_action)
