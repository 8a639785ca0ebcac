"""Hydra callback: set up the MLflow store and the sweep's parent run before jobs start.

Two joblib workers that open a fresh sqlite store at once race to create its schema
(see docs/stack-notes), so the parent process creates the database, the experiment
and the parent run first, and leaves their ids in ``<sweep dir>/mlflow_sweep.json``
for the jobs (and for the analysis, which finds a sweep's runs there).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

SWEEP_FILE = "mlflow_sweep.json"
JOBS_DIR = "jobs"  # one record per finished job: <num>.json with its status
ACTIVE_SWEEPS: list[str] = []  # sweep dirs started in this process (for the summary)


def read_sweep_info(sweep_dir: str) -> dict[str, Any] | None:
    path = Path(sweep_dir) / SWEEP_FILE
    return json.loads(path.read_text()) if path.exists() else None


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Refuse a bad launcher setting or store in one line, exit 2 (SystemExit passes
        Hydra's callback wrapper, which turns any Exception into a warning and goes on)."""
        from ..config import ConfigError
        from .preflight import TrackingStoreError

        try:
            _check_launcher(config.hydra.launcher)
            if config.tracking.enabled:
                self._start_sweep(config)
        except (ConfigError, TrackingStoreError) as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None

    def _start_sweep(self, config: DictConfig) -> None:
        from .mlflow_store import client, code_version, ensure_experiment
        from .preflight import check_store
        from .resume import process_tags

        uri, name = config.tracking.uri, config.tracking.experiment
        check_store(uri)  # before any job starts
        exp_id = ensure_experiment(uri, name)
        from .resume import mark_dead_runs

        store = client(uri)
        killed = mark_dead_runs(store, store.search_runs([exp_id], filter_string="attributes.status = 'RUNNING'"))
        if killed:
            print(f"marked {killed} run(s) KILLED: their processes are gone", file=sys.stderr)
        overrides = list(config.hydra.overrides.task)
        parent = client(uri).create_run(
            exp_id,
            run_name=f"sweep {Path(str(config.hydra.sweep.dir)).name}",
            tags={"kind": "sweep", "overrides": " ".join(overrides), "git_commit": code_version(),
                  **process_tags()},  # its pid: a later sweep marks it KILLED once the process is gone
        )
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        jobs = sweep_dir / JOBS_DIR
        if jobs.exists():  # records of an earlier launch of this sweep dir
            for old in jobs.glob("*.json"):
                old.unlink()
        jobs.mkdir(exist_ok=True)
        ACTIVE_SWEEPS.append(str(sweep_dir))
        info = {
            "jobs": _expected_jobs(overrides),
            "tracking_uri": uri,
            "experiment": name,
            "experiment_id": exp_id,
            "parent_run_id": parent.info.run_id,
            "overrides": overrides,
        }
        (sweep_dir / SWEEP_FILE).write_text(json.dumps(info, indent=2))

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        """In the worker: record how the job ended, for the sweep's summary."""
        from hydra.core.hydra_config import HydraConfig
        from hydra.core.utils import JobStatus
        from hydra.types import RunMode

        hc = HydraConfig.get()
        if hc.mode != RunMode.MULTIRUN:
            return
        jobs = Path(str(hc.sweep.dir)) / JOBS_DIR
        jobs.mkdir(parents=True, exist_ok=True)
        from ..runtime.job import JobFailure

        value = job_return._return_value
        failed = job_return.status == JobStatus.FAILED or isinstance(value, JobFailure)
        record = {
            "num": hc.job.num,
            "overrides": list(hc.overrides.task),
            "status": "FAILED" if failed else "COMPLETED",
            "error": (value.error if isinstance(value, JobFailure) else repr(value)) if failed else None,
        }
        (jobs / f"{hc.job.num}.json").write_text(json.dumps(record))


def _check_launcher(launcher) -> None:
    """joblib's ``n_jobs``: a whole number, not 0 (-1: one per core)."""
    from ..config import ConfigError

    n = launcher.get("n_jobs") if launcher is not None else None
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n == 0):
        raise ConfigError("hydra.launcher.n_jobs", f"must be a whole number of workers >= 1 (or -1: one per core), got {n!r}")


def _expected_jobs(overrides: list[str]) -> list[list[str]]:
    """The jobs a sweep's overrides expand to, as Hydra's basic sweeper orders them."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    return [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


def summarize_sweep(sweep_dir: str, interrupted: bool = False) -> list[dict]:
    """Print which jobs of a sweep failed or never finished (a killed worker stops the
    rest of its batch), close its parent run (KILLED if ``interrupted``); return those jobs."""
    records = {
        r["num"]: r for r in (json.loads(p.read_text()) for p in (Path(sweep_dir) / JOBS_DIR).glob("*.json"))
    }
    info = read_sweep_info(sweep_dir) or {}
    expected = info.get("jobs") or [records[n]["overrides"] for n in sorted(records)]
    bad = []
    for num, overrides in enumerate(expected):
        rec = records.get(num, {"num": num, "overrides": overrides, "status": "NOT FINISHED",
                                "error": "the job did not finish (its worker died, or the sweep stopped)"})
        if rec["status"] != "COMPLETED":
            bad.append(rec)
    if info.get("parent_run_id"):
        from .mlflow_store import client

        import logging

        from ..commands.errors import first_line

        status = "KILLED" if interrupted else "FAILED" if bad else "FINISHED"
        mlflow_log = logging.getLogger("mlflow")
        level, mlflow_log.level = mlflow_log.level, logging.CRITICAL  # its store logs a traceback first
        try:
            client(info["tracking_uri"]).set_terminated(info["parent_run_id"], status)
        except Exception as e:  # the store went away during the sweep: say so, report the jobs anyway
            print(f"warning: could not close the sweep's run {info['parent_run_id']} as {status}: "
                  f"{type(e).__name__}: {first_line(e)}", file=sys.stderr)
        finally:
            mlflow_log.setLevel(level)
    if bad:
        lines = [f"{len(bad)} of {len(expected)} jobs failed or did not finish (sweep {sweep_dir}):"]
        lines += [f"  #{j['num']} {' '.join(j['overrides'])}: {j['status']}: {j['error']}" for j in bad]
        lines.append("Run the same command again to run just these (finished jobs are skipped).")
        print("\n".join(lines), file=sys.stderr)
    return bad
