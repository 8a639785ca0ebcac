"""The top-level config schema: one job's full setting.

Each group field holds the schema of one registered option (see
``options.registry``); importing the axis packages here registers their options;
the Python defaults here serve ``Config()`` built without Hydra, and are the same
options ``conf/config.yaml`` picks by default.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..approximators.configs import ApproximatorConfig, TableApproximatorConfig
from ..domains.configs import BarConfig, DomainConfig
from ..learners.configs import LearnerConfig, ValueTableConfig
from ..measures.configs import MeasureConfig
from ..rewards.configs import ApproxDifferenceRewardConfig, RewardConfig
from .tracking import TrackingConfig

SCALES = ("smoke", "quick", "paper")


@dataclass
class Config:
    """One trial's (or one batch of trials') full setting.

    ``seed``: trial ``j`` of this job (``j < trials``) uses seed ``seed + j``; any
    non-negative integer is a seed, 0 included. ``trials``: statistical trials run
    batched inside this job (a tensor axis), each its own independent stream.
    ``log_every``: steps (or generations) between logged metric points.
    ``force``: a job whose resolved config already has a FINISHED run is skipped
    (so re-running a sweep runs only what is missing); ``force=true`` reruns it.
    """

    domain: DomainConfig = field(default_factory=BarConfig)
    reward: RewardConfig = field(default_factory=ApproxDifferenceRewardConfig)
    learner: LearnerConfig = field(default_factory=ValueTableConfig)
    approximator: ApproximatorConfig = field(default_factory=TableApproximatorConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    # factoredness / learnability after training (measure.samples > 0), dr-factoredness
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    scale: str = "quick"
    seed: int = 0
    trials: int = 1
    device: str = "cpu"
    log_every: int = 1000
    checkpoint: bool = True
    progress: str = "auto"
    # Rerun even when a FINISHED run with the same resolved config exists.
    force: bool = False
    # Where running jobs keep full-state checkpoints (<state_dir>/<config digest>.npz).
    state_dir: str = ".dr-state"
    # Free-form labels a sweep or pinned experiment adds (logged as tags).
    labels: dict[str, Any] = field(default_factory=dict)


def trial_seeds(cfg, first: int | None = None) -> list[int]:
    """The seeds of a job's batched trials: trial ``j`` uses ``seed + j`` (``first + j``
    when given, e.g. an independent sampling stream laid out like the trials)."""
    start = cfg.seed if first is None else first
    return [start + j for j in range(cfg.trials)]
