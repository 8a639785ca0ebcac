"""Typed config schema of the tracking options (``conf/tracking/*.yaml``): where a
job's runs are recorded. The store itself is the ``tracking`` package, above."""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..options import ConfigError, checks, register

# The store every command uses unless told otherwise (see store_uri): mlflow.db in the
# working folder or the nearest folder above it that has one.
DEFAULT_URI = "sqlite:///mlflow.db"
STORE_FILE = "mlflow.db"
PROJECT_MARKERS = (".git", "pyproject.toml")  # the search for mlflow.db stops at a project's root
LOCAL_SERVER = "http://127.0.0.1:5000"  # tracking=server without $MLFLOW_TRACKING_URI
NAME_LIMIT = 250  # characters of an experiment or run name that MLflow's stores keep
# scheme://user:password@host, also as Hydra escapes it in overrides (postgresql\://u\:pw@h)
_PASSWORD = re.compile(r"(://[^:@/\s\\]*\\?:)[^@\s]+@")


def without_password(text: str) -> str:
    """``text`` with the password of every URL in it shown as ``***``: what is printed
    or recorded of a store's URI (a PostgreSQL one holds its password)."""
    return _PASSWORD.sub(r"\1***@", text)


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


def store_uri(uri: str = DEFAULT_URI, cwd: str | None = None) -> str:
    """The store a command uses, found the same way by every command: a URI given
    (``tracking.uri=``, ``--tracking-uri``) as it is; else ``$MLFLOW_TRACKING_URI``;
    else ``mlflow.db`` in the working folder or the nearest folder above it that has
    one (up to the project's root: a folder with ``.git`` or ``pyproject.toml``, or
    the home folder); else a new ``mlflow.db`` in the working folder. The result is
    absolute, so every message names the file."""
    if uri != DEFAULT_URI:
        return uri
    env = os.environ.get("MLFLOW_TRACKING_URI", "").strip()
    if env:
        return env
    here = Path(cwd or os.getcwd()).absolute()
    home = Path.home().absolute()
    for folder in (here, *here.parents):
        if folder.parent == folder:  # the filesystem's root is nobody's project
            break
        if (folder / STORE_FILE).is_file():
            return f"sqlite:///{folder / STORE_FILE}"
        if folder == home or any((folder / m).exists() for m in PROJECT_MARKERS):
            break
    return f"sqlite:///{here / STORE_FILE}"


def add_uri_option(parser, default: str = DEFAULT_URI) -> None:
    """``--tracking-uri`` (alias ``--uri``), the one spelling every command takes
    (a subcommand passes ``argparse.SUPPRESS``: given there, it wins; else the main one);
    the default is found by :func:`store_uri`, as dr-train finds it."""
    parser.add_argument("--tracking-uri", "--uri", dest="uri", default=default, type=store_uri, metavar="URI",
                        help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else mlflow.db in this folder "
                             "or the nearest one above it that has one)")


register("tracking", "sqlite", TrackingConfig)
register("tracking", "server", ServerTrackingConfig)
