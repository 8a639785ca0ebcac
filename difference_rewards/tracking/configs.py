"""Typed config schema of the tracking options (``conf/tracking/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass

from .. import checks


@dataclass
class TrackingConfig:
    """Where and how runs are recorded.

    ``uri``: any MLflow tracking URI; the default is a sqlite file in the working
    directory. ``experiment``: the MLflow experiment that holds the runs (one per
    sweep or pinned experiment). ``flush_every``: metric points buffered before a
    ``log_batch`` call.
    """

    name: str = "sqlite"
    enabled: bool = True
    uri: str = "sqlite:///mlflow.db"
    experiment: str = "difference-rewards"
    run_name: str = ""
    flush_every: int = 200

    def validate(self, prefix: str = "tracking") -> None:
        checks.positive(f"{prefix}.flush_every", self.flush_every)
