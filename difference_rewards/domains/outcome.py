"""What a domain returns for one joint action: what every reward is computed from."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional


@dataclass
class StepOutcome:
    """One step of a batch of trials.

    ``actions``: ``[T, N]`` (discrete) or ``[..., N, action_dim]``; ``G``: the system
    evaluation per batch element ``[T]``; ``info``: domain data its analytic
    counterfactual needs (e.g. the bar's attendance); ``policy_probs``: a callable
    giving each agent's current action distribution, for approximators that need it;
    ``states``: each agent's local state (the rover's sensors), ``[..., N, obs_dim]``.
    """

    actions: Any
    G: Any
    info: Any = None
    policy_probs: Optional[Callable[[], Any]] = None
    states: Any = None
