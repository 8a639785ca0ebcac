"""Hydra callback: set up the MLflow store and the sweep's parent run before jobs start.

Two joblib workers that open a fresh sqlite store at once race to create its schema
(see docs/stack-notes), so the parent process creates the database, the experiment
and the parent run first, and leaves their ids in ``<sweep dir>/mlflow_sweep.json``
for the jobs (and for the analysis, which finds a sweep's runs there).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

SWEEP_FILE = "mlflow_sweep.json"


def read_sweep_info(sweep_dir: str) -> dict[str, Any] | None:
    path = Path(sweep_dir) / SWEEP_FILE
    return json.loads(path.read_text()) if path.exists() else None


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if not config.tracking.enabled:
            return
        from .mlflow_store import client, ensure_experiment, git_commit
        from .preflight import check_store

        uri, name = config.tracking.uri, config.tracking.experiment
        check_store(uri)  # before any job starts
        exp_id = ensure_experiment(uri, name)
        overrides = list(config.hydra.overrides.task)
        parent = client(uri).create_run(
            exp_id,
            run_name=f"sweep {Path(str(config.hydra.sweep.dir)).name}",
            tags={"kind": "sweep", "overrides": " ".join(overrides), "git_commit": git_commit()},
        )
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        info = {
            "tracking_uri": uri,
            "experiment": name,
            "experiment_id": exp_id,
            "parent_run_id": parent.info.run_id,
            "overrides": overrides,
        }
        (sweep_dir / SWEEP_FILE).write_text(json.dumps(info, indent=2))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        info = read_sweep_info(str(config.hydra.sweep.dir))
        if not info:
            return
        from .mlflow_store import client

        client(info["tracking_uri"]).set_terminated(info["parent_run_id"], "FINISHED")
