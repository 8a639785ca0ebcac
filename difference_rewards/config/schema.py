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


def _key(default, help: str, **kw):
    """A top-level key with its one line of help (``dr-train --help``, the reference)."""
    if callable(default) and not isinstance(default, (int, float, str, bool)):
        return field(default_factory=default, metadata={"help": help}, **kw)
    return field(default=default, metadata={"help": help}, **kw)


@dataclass
class Config:
    """One trial's (or one batch of trials') full setting; each field's ``help``
    says what it does."""

    domain: DomainConfig = _key(BarConfig, "the problem: the El Farol bar or the rover domain")
    reward: RewardConfig = _key(ApproxDifferenceRewardConfig, "what each agent learns from: G, D, D_hat or a critic")
    learner: LearnerConfig = _key(ValueTableConfig, "how agents learn: value tables (bar) or CCEA (rovers)")
    approximator: ApproximatorConfig = _key(TableApproximatorConfig, "each agent's private estimate of G (for D_hat)")
    tracking: TrackingConfig = _key(TrackingConfig, "where runs are recorded: an sqlite file or an MLflow server")
    measure: MeasureConfig = _key(MeasureConfig, "factoredness / learnability after training (measure.samples > 0)")
    scale: str = _key("quick", "the budget: smoke (seconds), quick (minutes) or paper (the published sizes)")
    seed: int = _key(0, "trial j of this job uses seed + j; any non-negative integer, 0 included")
    trials: int = _key(1, "statistical trials run batched inside this job (a tensor axis), each its own stream")
    device: str = _key("cpu", "cpu, cuda or cuda:N (torch-backed learners; value tables run on the CPU)")
    log_every: int = _key(1000, "steps (or generations) between logged metric points")
    checkpoint: bool = _key(True, "save the final tables or policies as run artifacts")
    checkpoint_seconds: float = _key(
        60.0, "write a resume checkpoint at least this often (wall seconds, on a logged step); 0: only "
        "every learner.checkpoint_every steps")
    progress: str = _key("auto", "progress bar: auto (on a terminal, quiet in CI and workers), on or off")
    force: bool = _key(False, "rerun even when a FINISHED run with the same resolved config exists")
    state_dir: str = _key(".dr-state", "where running jobs keep resume checkpoints (<state_dir>/<digest>.npz)")
    labels: dict[str, Any] = _key(dict, "free-form labels a sweep or pinned experiment adds (logged as tags)")


def trial_seeds(cfg, first: int | None = None) -> list[int]:
    """The seeds of a job's batched trials: trial ``j`` uses ``seed + j`` (``first + j``
    when given, e.g. an independent sampling stream laid out like the trials)."""
    start = cfg.seed if first is None else first
    return [start + j for j in range(cfg.trials)]
