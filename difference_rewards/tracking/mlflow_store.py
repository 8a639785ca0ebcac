"""One MLflow run per job, written through MlflowClient (no global MLflow state).

Metrics are buffered and sent with ``log_batch``; artifacts are the resolved config,
the checkpoint (``checkpoint.npz``, plain arrays, loads with ``allow_pickle=False``)
and the learning curve (``curve.csv``).
"""
from __future__ import annotations

import csv
import fcntl
import glob
import json
import logging
import os
import sqlite3
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..base import __version__
from ..base.interrupts import atomic
from ..config import Checked, from_yaml, trial_seeds
from ..config.tracking import without_password
from ..experiment.checkpoints import CheckpointError
from .preflight import TrackingStoreError, check_store, file_identity, require_store, sqlite_file, sqlite_has_run
from .resume import finished_run, process_tags

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
# A tracking server that is gone is said within about a minute, not after MLflow's default
# of 7 retries with doubling waits and a 120 s timeout per try (minutes per call); a user's
# own settings of these win.
for _name, _value in (("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "3"), ("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1"),
                      ("MLFLOW_HTTP_REQUEST_TIMEOUT", "15")):
    os.environ.setdefault(_name, _value)

PARAM_LIMIT = 6000  # MLflow's longest param value; longer ones live in config.yaml


_READY: set[str] = set()  # sqlite stores whose schema this process has seen created


def client(uri: str):
    """An MlflowClient. The first one per sqlite file in a process opens the store under
    an exclusive file lock: MLflow creates and migrates the schema on first open, and
    two processes doing that at once on a fresh file break it for good."""
    from mlflow.tracking import MlflowClient  # mlflow: 2.5 s, not needed for --help or a refused config

    # MLflow's store logs each database error with its traceback before raising it: every
    # command reports it in one line (a job's FAILED run keeps the traceback)
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.CRITICAL)
    if uri.startswith(("http://", "https://")):  # a request cut short leaves the server's store whole
        return MlflowClient(tracking_uri=uri)
    if not uri.startswith("sqlite:///") or uri in _READY:
        return AtomicClient(MlflowClient(tracking_uri=uri))
    db = uri[len("sqlite:///"):]
    # the lock file sits beside the db, so every process on it finds the same one; the
    # block holds every interrupt, as a half-made schema breaks the file for good
    with atomic(strict=True), open(f"{db}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not os.path.exists(db) or os.path.getsize(db) == 0:
            _create_whole(db)
        try:
            c = MlflowClient(tracking_uri=uri)  # opens the store: an older schema is migrated here (seconds)
            c.search_experiments(max_results=1)
        except Exception as e:
            if "already exists" not in str(e):
                raise
            raise TrackingStoreError(uri, _half_made(db)) from None
    _READY.add(uri)
    return AtomicClient(c)


def _half_made(db: str) -> str:
    """What to say of a store whose schema a killed process left half made or migrated."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
            runs = con.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.Error:
        runs = 0
    if runs:
        return (f"{db!r} holds {runs} run{'s' * (runs != 1)} and a half-migrated MLflow schema (a process was killed while it "
                "migrated the store): restore a backup, or record elsewhere")
    return (f"{db!r} holds a half-made MLflow schema and no runs (a process was killed while it created the "
            "store): delete it, or record elsewhere")


CREATING = ".creating-"  # <db>.creating-<pid>: a store being made, moved into place once whole


def _create_whole(db: str) -> None:
    """Make a fresh store's schema in a file beside ``db`` and move it into place: a
    SIGKILL (which no interrupt guard holds) while MLflow creates its tables then leaves
    no store at all, not one that no later open can migrate. The caller holds the lock."""
    from mlflow.tracking import MlflowClient  # mlflow: 2.5 s, as in client()

    db = os.path.realpath(db)  # a symlink's target is the store, made in its folder
    for stale in Path(db).parent.glob(glob.escape(Path(db).name) + CREATING + "*"):  # a creator killed earlier
        stale.unlink(missing_ok=True)
    part = f"{db}{CREATING}{os.getpid()}"
    c = MlflowClient(tracking_uri=f"sqlite:///{part}")
    c.search_experiments(max_results=1)
    store = getattr(getattr(c, "_tracking_client", None), "store", None)
    if getattr(store, "engine", None) is not None:  # no connection is left on the moved file
        store.engine.dispose()
    os.replace(part, db)


class AtomicClient:
    """An MlflowClient whose calls an interrupt waits for: one raised inside a store call
    can leave the sqlite file locked, and the run then cannot be closed (base/interrupts.py).
    A tracking server's client is not held: an interrupt then ends a call to a server
    that does not answer at once, instead of after its retries."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        if name == "_inner":  # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        attr = getattr(self._inner, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            with atomic():
                return attr(*args, **kwargs)

        return call


# The MLflow UI (3.x) opens an experiment without this tag on its GenAI page; with it,
# on its runs, as its own "model training" switch does.
EXPERIMENT_KIND = {"mlflow.experimentKind": "custom_model_development"}


def ensure_experiment(uri: str, name: str) -> str:
    """The id of experiment ``name`` in the store at ``uri``, creating both if needed;
    the experiment is tagged as model training for the MLflow UI."""
    c = client(uri)
    exp = c.get_experiment_by_name(name)
    if exp is None:
        try:
            return c.create_experiment(name, tags=EXPERIMENT_KIND)
        except Exception:  # created meanwhile by another process
            exp = c.get_experiment_by_name(name)
            if exp is None:
                raise
    for k, v in EXPERIMENT_KIND.items():
        if exp.tags.get(k) != v:  # made by an older version, or by hand
            c.set_experiment_tag(exp.experiment_id, k, v)
    return exp.experiment_id


def code_version() -> str:
    """The git commit of the checkout this package runs from, else ``v<version>`` of
    the installed package (a wheel has no git history)."""
    package = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(["git", "-C", str(package), "rev-parse", "--show-toplevel", "HEAD"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return f"v{__version__}"
    lines = out.stdout.split()
    if out.returncode == 0 and len(lines) == 2 and Path(lines[0]).resolve() == package.parent:
        return lines[1]
    return f"v{__version__}"


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """{'domain': {'n_agents': 5}} -> {'domain.n_agents': '5'}."""
    out: dict[str, str] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = without_password(str(v))  # a store's URI keeps no password
    return out


def write_checkpoint(folder: Path, state: dict[str, np.ndarray], spec: dict) -> None:
    """``checkpoint.npz`` (plain arrays, no pickles) and, if given, ``policy_spec.json``."""
    np.savez(folder / "checkpoint.npz", **state)
    if spec:
        (folder / "policy_spec.json").write_text(json.dumps(spec, indent=2))


def metric_entities(step: int, metrics: dict[str, np.ndarray], seeds: list[int]) -> list:
    """MLflow Metrics for per-trial arrays: ``name`` (the mean over trials) and, with
    several trials, ``name/seed_<s>``."""
    from mlflow.entities import Metric  # mlflow: 2.5 s, as in client()

    ts = int(time.time() * 1000)
    out = []
    for name, values in metrics.items():
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        out.append(Metric(name, float(values.mean()), ts, step))
        if len(seeds) > 1:
            out.extend(Metric(f"{name}/seed_{s}", float(v), ts, step) for s, v in zip(seeds, values))
    return out


def log_metrics(uri: str, run_id: str, step: int, metrics: dict[str, np.ndarray], seeds: list[int]) -> None:
    """Add per-trial metrics to an existing run (its status is left as it is)."""
    c = client(uri)
    items = metric_entities(step, metrics, seeds)
    for i in range(0, len(items), 1000):
        c.log_batch(run_id, metrics=items[i : i + 1000])


def read_run(uri: str, run_id: str, extra: tuple[str, ...] = ()):
    """A finished run's typed config, checkpoint arrays and ``extra`` text artifacts.

    Returns ``(run, cfg, state, texts)``; raises CheckpointError naming what is missing
    or unreadable (checkpoints load without pickles)."""
    require_store(uri)
    if sqlite_has_run(uri, run_id) is False:  # said before MLflow's seconds of start-up
        raise CheckpointError(f"run {run_id}", f"no such run in the store {uri}")
    c = client(uri)
    try:
        run = c.get_run(run_id)
    except Exception as e:
        raise CheckpointError(f"run {run_id}", f"no such run in the store {uri}") from None
    names = ("config.yaml", "checkpoint.npz", *extra)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            paths = {n: Path(c.download_artifacts(run_id, n, tmp)) for n in names}
        except Exception as e:
            state = "" if run.info.status == "FINISHED" else f" (the run is {run.info.status}, not FINISHED)"
            raise CheckpointError(f"run {run_id}", f"lacks one of {list(names)}{state}") from None
        try:
            with np.load(paths["checkpoint.npz"], allow_pickle=False) as z:
                state = {k: z[k] for k in z.files}
        except Exception as e:
            raise CheckpointError(f"run {run_id}", f"checkpoint.npz is not a readable checkpoint ({e})") from None
        cfg = from_yaml(paths["config.yaml"].read_text())
        texts = {n: paths[n].read_text() for n in extra}
    return run, cfg, state, texts


def job_tags(checked: Checked, choices: dict[str, str], overrides: str) -> dict[str, str]:
    """The tags a job's run carries: options, seeds, scale, overrides, code version."""
    cfg, commit = checked.cfg, code_version()
    return {
        **choices,
        **process_tags(),
        "config_digest": checked.digest,
        "seed": str(cfg.seed),
        "seeds": ",".join(str(s) for s in trial_seeds(cfg)),
        "trials": str(cfg.trials),
        "scale": cfg.scale,
        "overrides": without_password(overrides),
        "git_commit": commit,
        "mlflow.source.git.commit": commit,
        **{f"label.{k}": str(v) for k, v in cfg.labels.items()},
    }


@dataclass
class Opened:
    """How :meth:`RunTracker.open` found a job. ``finished``: the earlier FINISHED run
    of its config (nothing was opened: the job is skipped); ``resumed``: its
    interrupted run was reopened; else a new run was started."""

    finished: Any = None
    resumed: bool = False


class RunTracker:
    """Records one job as one MLflow run (a child of the sweep's parent run, if any)."""

    def __init__(self, uri: str, experiment: str, run_name: str, flush_every: int = 200,
                 checkpointed: bool = False):
        self.uri, self.experiment, self.run_name = uri, experiment, run_name
        self.flush_every = flush_every
        # checkpointed: points are sent only with each checkpoint, and a failed run drops
        # the ones after the last, which its resume computes again (no point logged twice)
        self.checkpointed = checkpointed
        self._buffer: list = []
        self.rows: list[dict[str, Any]] = []  # the learning curve, also saved as curve.csv
        # after reopen: each metric's last step MLflow holds (None: not reopened). A kill
        # can land after points were sent and before their checkpoint was saved; the
        # resumed run computes those steps again, and they are not sent twice.
        self._held: dict[str, int] | None = None
        self.run_id: str | None = None
        self.experiment_id: str | None = None
        # the job's own start (epoch seconds): a new run starts then, so MLflow's
        # Duration is the job's wall time, as dr-train prints it
        self.started_at = time.time()
        self.ended_at: float | None = None
        self.run_start_ms = 0  # the run's start as the store holds it: its end is never before it
        self._identity: tuple[int, int] | None = None  # the sqlite file's (device, inode) once the run is open

    @classmethod
    def for_job(cls, checked: Checked, checkpointed: bool) -> "RunTracker":
        """The tracker of one job, before it has a run (no store access yet). With
        checkpoints, metrics reach MLflow only with each checkpoint, so a resumed run
        never logs a point twice."""
        t = checked.cfg.tracking
        return cls(t.uri, t.experiment, "", 10**9 if checkpointed else t.flush_every, checkpointed=checkpointed)

    def open(self, checked: Checked, run_name: str, params: dict[str, Any], choices: dict[str, str], overrides: str,
             parent_run_id: str | None = None, resume: dict | None = None, thorough: bool = True,
             on_orphaned=None) -> Opened:
        """Open the job's run: check the store (``thorough``: sqlite's quick_check too),
        find a FINISHED run of its digest (returned, unless ``force``), else reopen the
        interrupted run its checkpoint meta ``resume`` names, else start a new run with
        ``params`` (a nested config, flattened here) and :func:`job_tags` of ``choices``
        and ``overrides``; ``on_orphaned()`` is called first when ``resume`` names a run
        that cannot be continued."""
        db = sqlite_file(self.uri)
        if parent_run_id and db is not None and (not db.exists() or sqlite_has_run(self.uri, parent_run_id) is False):
            # a deleted store would be made again, empty, by MLflow: the job's run would name a parent no store holds
            raise TrackingStoreError(self.uri, f"it no longer holds the sweep's run {parent_run_id}: the store was "
                                               "deleted or replaced while the sweep ran")
        check_store(self.uri, thorough=thorough)
        store = client(self.uri)
        experiment_id = ensure_experiment(self.uri, self.experiment)
        done = finished_run(store, experiment_id, checked.digest)
        if done is not None and not checked.cfg.force:
            return Opened(finished=done)
        self.run_name = checked.cfg.tracking.run_name or run_name
        old_run = _resumable_run(store, resume, experiment_id)
        if old_run is not None:
            print(f"resuming run {old_run} from its checkpoint at step {resume['step']}")
            self.reopen(old_run, resume["rows"], process_tags())
            self._identity = file_identity(self.uri)
            return Opened(resumed=True)
        if resume is not None and on_orphaned is not None:
            on_orphaned()
        self.start(flatten(params), job_tags(checked, choices, overrides), parent_run_id)
        self._identity = file_identity(self.uri)
        return Opened()

    def start(self, params: dict[str, str], tags: dict[str, str], parent_run_id: str | None = None) -> str:
        from mlflow.entities import Param  # mlflow: 2.5 s, as in client()

        self._client = client(self.uri)
        exp_id = self.experiment_id = ensure_experiment(self.uri, self.experiment)
        tags = dict(tags)
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        with atomic():  # an interrupt held by create_run finds run_id set, so fail() closes the run
            run = self._client.create_run(exp_id, run_name=self.run_name, tags=tags,
                                          start_time=int(self.started_at * 1000))
            self.run_id = run.info.run_id
        self.run_start_ms = run.info.start_time or 0
        items = [Param(k, v) for k, v in params.items() if len(v) <= PARAM_LIMIT]
        for i in range(0, len(items), 100):  # log_batch takes at most 100 params
            self._client.log_batch(self.run_id, params=items[i : i + 100])
        return self.run_id

    def reopen(self, run_id: str, rows: list[dict[str, Any]], tags: dict[str, str]) -> str:
        """Continue an interrupted run (resumed from its checkpoint) instead of a new one."""
        self._client = client(self.uri)
        self.run_id = run_id
        info = self._client.get_run(run_id).info
        self.experiment_id, self.run_start_ms = info.experiment_id, info.start_time or 0
        self.rows = list(rows)
        for k, v in tags.items():
            self._client.set_tag(run_id, k, v)
        self._client.update_run(run_id, status="RUNNING")
        self._send_missing(rows)
        return run_id

    def set_tag(self, key: str, value: str) -> None:
        self._client.set_tag(self.run_id, key, value)

    def _send_missing(self, rows: list[dict[str, Any]]) -> None:
        """Send the checkpoint's points that MLflow lacks (a kill between saving the
        checkpoint and sending its points), by the last step MLflow holds per metric."""
        seeds = sorted({r["seed"] for r in rows})
        by_step: dict[tuple[int, str], dict[int, float]] = {}
        for r in rows:
            by_step.setdefault((int(r["step"]), r["metric"]), {})[r["seed"]] = r["value"]
        self._held = {}
        for (step, name), values in sorted(by_step.items()):
            if step > self._last_held(name):
                self._buffer.extend(metric_entities(step, {name: [values[s] for s in seeds]}, seeds))
        self.flush()

    def _last_held(self, name: str) -> int:
        """The last step of ``name`` that MLflow held when the run was reopened."""
        if name not in self._held:
            history = self._client.get_metric_history(self.run_id, name)
            self._held[name] = max((h.step for h in history), default=-1)
        return self._held[name]

    def log_step(self, step: int, metrics: dict[str, np.ndarray], seeds: list[int]) -> None:
        """Per-trial arrays -> ``name`` (mean over the job's trials) and, with several
        trials, ``name/seed_<s>`` for each."""
        fresh = metrics if self._held is None else {n: v for n, v in metrics.items() if step > self._last_held(n)}
        self._buffer.extend(metric_entities(step, fresh, seeds))
        for name, values in metrics.items():
            for s, v in zip(seeds, np.asarray(values, dtype=np.float64).reshape(-1)):
                self.rows.append({"step": step, "seed": s, "metric": name, "value": float(v)})
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def _same_store(self) -> None:
        """The store is still the file the run was opened in: sqlite keeps writing into
        a deleted file through an open connection, and a new one makes a fresh file."""
        if self._identity is not None and file_identity(self.uri) != self._identity:
            raise TrackingStoreError(self.uri, "the store was deleted or replaced while the job ran; its points "
                                               "would be lost")

    def flush(self) -> None:
        self._same_store()
        for i in range(0, len(self._buffer), 1000):  # log_batch takes at most 1000 metrics
            self._client.log_batch(self.run_id, metrics=self._buffer[i : i + 1000])
        self._buffer = []

    def log_checkpoint(self, step: int, state: dict[str, np.ndarray], spec: dict) -> None:
        """An intermediate checkpoint: ``checkpoints/step_<step>/checkpoint.npz`` (+ spec)."""
        self.flush()
        with tempfile.TemporaryDirectory() as tmp:
            write_checkpoint(Path(tmp), state, spec)
            self._client.log_artifacts(self.run_id, tmp, artifact_path=f"checkpoints/step_{step:07d}")

    def finish(self, config_yaml: str, state: dict[str, np.ndarray], spec: dict | None = None,
               status: str = "FINISHED") -> None:
        self.flush()
        with tempfile.TemporaryDirectory() as tmp:
            Path(tmp, "config.yaml").write_text(config_yaml)
            if state:
                write_checkpoint(Path(tmp), state, spec or {})
            with open(Path(tmp, "curve.csv"), "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=["step", "seed", "metric", "value"])
                w.writeheader()
                w.writerows(self.rows)
            self._client.log_artifacts(self.run_id, tmp)
        self.ended_at = time.time()
        self._client.set_terminated(self.run_id, status, end_time=self._end_ms())

    def _end_ms(self) -> int:
        """Now, or the run's start where the clock was set back since (a negative
        duration in the UI otherwise)."""
        return max(int(time.time() * 1000), self.run_start_ms)

    def fail(self, message: str, status: str = "FAILED") -> None:
        """Close the run ``status`` (FAILED, or KILLED when interrupted) with the traceback."""
        if self.run_id is None:
            return
        try:  # each store call holds an interrupt; the finally still closes the run
            if self.checkpointed:
                self._buffer = []
            else:
                self.flush()
            c = client(self.uri)
            c.set_tag(self.run_id, "error", message[-5000:])
            c.log_text(self.run_id, message, "error.txt")  # the full traceback
        finally:
            for attempt in range(4):  # an interrupt inside a store call can leave that session unusable
                try:
                    client(self.uri).set_terminated(self.run_id, status, end_time=self._end_ms())
                    break
                except Exception:
                    if attempt == 3:
                        raise
                    time.sleep(0.5)


def _resumable_run(store, meta, experiment_id: str) -> str | None:
    """The interrupted MLflow run a checkpoint belongs to, if it can be continued: it
    exists in this store, is not FINISHED, and is in the configured experiment."""
    if not meta or not meta.get("run_id"):
        return None
    try:
        run = store.get_run(meta["run_id"])
    except Exception:  # deleted, or another store
        return None
    if run.info.experiment_id != experiment_id:
        print(f"checkpoint's run {run.info.run_id} is in another experiment ({run.info.experiment_id}, "
              f"not {experiment_id}); not continuing it there")
        return None
    return run.info.run_id if run.info.status != "FINISHED" else None


VIEW_KEY = "dr-runs"  # the shared view dr-ui's links open (?viewStateShareKey=dr-runs)
FIRST_METRICS = ("G", "G_greedy")  # the result first: the mean G of a job's trials, then its greedy G


def share_runs_view(c, experiment_id: str) -> str:
    """Write the MLflow UI's shared view of an experiment (the tag
    ``mlflow.sharedViewState.<VIEW_KEY>``, what the UI's own "Share" writes): its runs
    grouped by reward, the chart view opening on one chart per mean metric, G first,
    and those metrics and the reward and seeds as table columns. Only what was
    measured: the metrics the runs hold. Returns the share key."""
    runs = c.search_runs([experiment_id], max_results=1000)
    measured = {k for r in runs for k in r.data.metrics if "/" not in k}
    metrics = [m for m in FIRST_METRICS if m in measured] + sorted(measured - set(FIRST_METRICS))

    def chart(key: str) -> dict:  # a line chart card as the UI 3.18 makes one (LineChartCardConfig)
        return {"uuid": f"dr-{key}", "type": "LINE", "runsCountToCompare": 10, "metricSectionId": "default",
                "deleted": False, "isGenerated": True, "displayName": key, "metricKey": key, "lineSmoothness": 0,
                "xAxisScaleType": "linear", "scaleType": "linear", "range": {}, "xAxisKey": "step",
                "selectedXAxisMetricKey": "", "yAxisKey": "metric", "yAxisExpressions": [], "ignoreOutliers": False,
                "useGlobalXaxisKey": True, "useGlobalLineSmoothing": True}

    state = {
        "searchFilter": "", "orderByKey": "attributes.start_time", "orderByAsc": False, "startTime": "ALL",
        "lifecycleFilter": "Active", "datasetsFilter": [], "modelVersionFilter": "All Runs",
        "selectedColumns": [f"metrics.`{m}`" for m in metrics] + ["tags.`reward`", "tags.`seeds`"],
        "groupBy": {"aggregateFunction": "average", "groupByKeys": [{"mode": "tag", "groupByData": "reward"}]},
        "groupsExpanded": {}, "useGroupedValuesInCharts": True, "hideEmptyCharts": True,
        "compareRunCharts": [chart(m) for m in metrics],
        "compareRunSections": [{"display": True, "name": "Mean over each job's trials", "uuid": "default",
                                "isReordered": True}],
        "isAccordionReordered": True,
    }
    c.set_experiment_tag(experiment_id, f"mlflow.sharedViewState.{VIEW_KEY}", json.dumps(state))
    return VIEW_KEY
