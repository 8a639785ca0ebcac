"""Typed config schema of the tracking options (``conf/tracking/*.yaml``): where a
job's runs are recorded. The store itself is the ``tracking`` package, above."""
from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..options import ConfigError, checks, register

# The store every command uses unless told otherwise: sqlite in the working directory.
DEFAULT_URI = "sqlite:///mlflow.db"
LOCAL_SERVER = "http://127.0.0.1:5000"  # tracking=server without $MLFLOW_TRACKING_URI
NAME_LIMIT = 250  # characters of an experiment or run name that MLflow's stores keep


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
    uri: str = DEFAULT_URI
    experiment: str = "difference-rewards"
    run_name: str = ""
    flush_every: int = 200

    def validate(self, prefix: str = "tracking") -> None:
        checks.positive(f"{prefix}.flush_every", self.flush_every)
        if not self.experiment.strip():
            raise ConfigError(f"{prefix}.experiment", "must name an MLflow experiment, got an empty name")
        for key, limit in (("experiment", NAME_LIMIT), ("run_name", NAME_LIMIT)):
            if len(getattr(self, key)) > limit:
                raise ConfigError(f"{prefix}.{key}", f"is {len(getattr(self, key)):,} characters; MLflow keeps at most {limit}")


@dataclass
class ServerTrackingConfig(TrackingConfig):
    """A shared MLflow tracking server (``dr-tracking-server``, or the lab's own).

    ``uri`` defaults to ``$MLFLOW_TRACKING_URI``, else http://127.0.0.1:5000; a server
    behind basic auth takes ``MLFLOW_TRACKING_USERNAME`` / ``MLFLOW_TRACKING_PASSWORD``
    from the environment. Artifacts go through the server (``--serve-artifacts``).
    """

    name: str = "server"
    uri: str = field(default_factory=lambda: os.environ.get("MLFLOW_TRACKING_URI") or LOCAL_SERVER)

    def validate(self, prefix: str = "tracking") -> None:
        super().validate(prefix)
        if not self.uri.startswith(("http://", "https://")):
            raise ConfigError(f"{prefix}.uri", f"tracking=server needs an http(s) server URI, got {self.uri!r}")


def add_uri_option(parser, default: str = DEFAULT_URI) -> None:
    """``--tracking-uri`` (alias ``--uri``), the one spelling every command takes
    (a subcommand passes ``argparse.SUPPRESS``: given there, it wins; else the main one)."""
    parser.add_argument("--tracking-uri", "--uri", dest="uri", default=default,
                        help=f"MLflow tracking URI (default: {DEFAULT_URI})")


register("tracking", "sqlite", TrackingConfig)
register("tracking", "server", ServerTrackingConfig)
