"""A sweep's orchestration in the parent process: the Hydra callback that sets up
the MLflow store and the parent run before jobs start, the jobs a sweep expands to,
its progress bar, and its summary at the end.

Two joblib workers that open a fresh sqlite store at once race to create its schema
(see docs/stack-notes), so the parent process creates the database, the experiment
and the parent run first, and leaves their ids in ``<sweep dir>/mlflow_sweep.json``
for the jobs (and for the analysis, which finds a sweep's runs there).
"""
from __future__ import annotations

import csv
import itertools
import json
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import JobStatus
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from mlflow.exceptions import MlflowException
from omegaconf import DictConfig, open_dict, read_write

from ..base.errors import first_line
from ..base.progress import progress_bar
from ..config.compose import composition_error, strict_bools
from ..config.digest import check
from ..config.jobs import JobConfigs, check_jobs_compose
from ..config.tracking import store_uri, without_password
from ..options import ConfigError
from ..tracking.mlflow_store import client, code_version, ensure_experiment
from ..tracking.preflight import TrackingStoreError, check_store
from ..tracking.resume import mark_dead_runs, process_tags
from .summary import sweep_table, ui_hint
from .sweep_figure import learning_curves

SWEEP_FILE = "mlflow_sweep.json"
JOBS_DIR = "jobs"  # one record per finished job: <num>.json with its status
ACTIVE_SWEEPS: list[str] = []  # sweep dirs started in this process (for the summary)
UNCLOSED: list[str] = []  # sweeps whose run the store could not be reached to close
_PROGRESS: dict[str, "SweepProgress"] = {}  # sweep dir -> its progress bar, in the parent
_JOB_START: list[float | None] = [None]  # when this worker's current job started


@dataclass(frozen=True)
class JobFailure:
    """What a sweep job returns when it fails, with the one-line reason."""

    error: str


@dataclass(frozen=True)
class JobDone:
    """What a job returns when it ends well: each trial's final G; ``skipped`` when it had
    FINISHED before (its run is ``run_id``); ``seconds``: its own wall time, which is its
    MLflow run's Duration (None when skipped: it ran nothing)."""

    G: tuple[float, ...]
    skipped: bool = False
    seconds: float | None = None
    run_id: str | None = None

    @property
    def mean(self) -> float | None:
        return sum(self.G) / len(self.G) if self.G else None


def read_sweep_info(sweep_dir: str) -> dict[str, Any] | None:
    path = Path(sweep_dir) / SWEEP_FILE
    return json.loads(path.read_text()) if path.exists() else None


class MlflowSweepCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Refuse a bad launcher setting or store in one line, exit 2 (SystemExit passes
        Hydra's callback wrapper, which turns any Exception into a warning and goes on)."""
        try:
            _check_launcher(config)
            compose_each(config)
            _check_sweep_dir(Path(str(config.hydra.sweep.dir)))
            if config.tracking.enabled:
                self._start_sweep(config)
        except (ConfigError, TrackingStoreError) as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
        except HydraException as e:  # a job that does not compose: refused before the store or a worker
            print(f"error: {composition_error(e)}", file=sys.stderr)
            raise SystemExit(2) from None
        except MlflowException as e:  # the store refused the sweep's experiment or run
            print(f"error: the tracking store refused the sweep: {first_line(e)}", file=sys.stderr)
            raise SystemExit(2) from None

    def _start_sweep(self, config: DictConfig) -> None:
        uri, name = store_uri(config.tracking.uri), config.tracking.experiment
        check_store(uri)  # before any job starts
        exp_id = ensure_experiment(uri, name)
        store = client(uri)
        killed = mark_dead_runs(store, store.search_runs([exp_id], filter_string="attributes.status = 'RUNNING'"))
        if killed:
            print(f"marked {killed} run(s) KILLED: their processes are gone", file=sys.stderr)
        overrides = list(config.hydra.overrides.task)
        run_name = f"sweep {Path(str(config.hydra.sweep.dir)).name}"
        shown = without_password(" ".join(overrides))  # what the store keeps of a PostgreSQL URI
        tags = {"kind": "sweep", "overrides": shown, "git_commit": code_version(),
                "mlflow.note.content": "dr-train -m " + shown,  # the run's description in the UI
                **process_tags()}  # its pid: a later sweep marks it KILLED once the process is gone
        parent = earlier_parent(store, exp_id, tags["overrides"])
        if parent is not None:  # the same sweep again: its run goes on (finished jobs are SKIPPED)
            for k, v in tags.items():
                store.set_tag(parent.info.run_id, k, v)
            store.update_run(parent.info.run_id, status="RUNNING")
            print(f"continuing the sweep's run {parent.info.run_id} (jobs that finished before are skipped)",
                  file=sys.stderr)
        else:
            parent = store.create_run(exp_id, run_name=run_name, tags=tags)
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        jobs = sweep_dir / JOBS_DIR
        if jobs.exists():  # records of an earlier launch of this sweep dir
            for old in jobs.glob("*.json"):
                old.unlink()
        jobs.mkdir(exist_ok=True)
        ACTIVE_SWEEPS.append(str(sweep_dir))
        try:
            expected = expand_sweep(overrides)
        except HydraException:  # a sweeper plugin's sweep (or a glob): the summary lists the jobs that reported
            expected = None
        info = {
            "jobs": expected,
            "tracking_uri": uri,
            "experiment": name,
            "experiment_id": exp_id,
            "parent_run_id": parent.info.run_id,
            "overrides": overrides,
        }
        (sweep_dir / SWEEP_FILE).write_text(json.dumps(info, indent=2))
        _PROGRESS[str(sweep_dir)] = SweepProgress(jobs, len(expected) if expected else None, config.get("progress", "auto"))

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        _JOB_START[0] = time.monotonic()

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        """In the worker: record how the job ended, for the sweep's summary."""
        hc = HydraConfig.get()
        if hc.mode != RunMode.MULTIRUN:
            return
        jobs = Path(str(hc.sweep.dir)) / JOBS_DIR
        jobs.mkdir(parents=True, exist_ok=True)
        value = job_return._return_value
        failed = job_return.status == JobStatus.FAILED or isinstance(value, JobFailure)
        done = value if isinstance(value, JobDone) and not failed else None
        record = {
            "num": hc.job.num,
            "overrides": list(hc.overrides.task),
            "status": "FAILED" if failed else "SKIPPED" if done is not None and done.skipped else "COMPLETED",
            "error": (value.error if isinstance(value, JobFailure) else repr(value)) if failed else None,
            "reward": str(hc.runtime.choices.get("reward")),
            "G": done.mean if done is not None else None,  # the job's final mean G
            "G_trials": list(done.G) if done is not None else [],  # each trial's, for the sweep's pooled mean
            # its run's Duration; none when skipped; a failed job's from its start here
            "seconds": done.seconds if done is not None else (
                time.monotonic() - _JOB_START[0] if failed and _JOB_START[0] is not None else None),
            "run_id": done.run_id if done is not None else None,
        }
        (jobs / f"{hc.job.num}.json").write_text(json.dumps(record))


def earlier_parent(store, experiment_id: str, overrides: str):
    """The parent run an earlier launch of the same sweep (the same overrides, in this
    experiment; its folder may differ: a bare ``-m`` names it by the time) made, if any."""
    runs = store.search_runs([experiment_id], "tags.kind = 'sweep'", order_by=["attributes.start_time DESC"],
                             max_results=1000)
    return next((r for r in runs if r.data.tags.get("overrides") == overrides), None)


def _close_dead_children(c, info: dict, wait: float = 10.0) -> None:
    """After an interrupt, the job runs whose workers were stopped (joblib ends them
    without a word) are closed KILLED as their processes go."""
    query = f"tags.mlflow.parentRunId = '{info['parent_run_id']}' and attributes.status = 'RUNNING'"
    deadline = time.monotonic() + wait
    while True:
        running = c.search_runs([info["experiment_id"]], filter_string=query)
        if not running or time.monotonic() > deadline:
            return
        mark_dead_runs(c, running)
        time.sleep(0.3)


SERVER_WAIT_S = 30.0  # how long a sweep's end waits for its tracking server to answer again (a restart)


def _server_back(uri: str, wait: float) -> None:
    """Return once the tracking server answers its health check; raise TrackingStoreError
    after ``wait`` seconds (at once after an interrupt), not after every call's retries."""
    deadline, said = time.monotonic() + wait, False
    while True:
        try:
            return check_store(uri, timeout=2.0)
        except TrackingStoreError:
            if time.monotonic() >= deadline:
                raise
            if not said:
                print(f"the tracking server {uri} does not answer; waiting up to {wait:.0f} s for it to close "
                      "the sweep's run", file=sys.stderr, flush=True)
                said = True
            time.sleep(1.0)


def _write_table(sweep_dir: Path, table: list[dict], text: str) -> None:
    (sweep_dir / "summary.md").write_text(f"```\n{text}\n```\n")
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["num", "overrides", "status", "G", "seconds", "error"])
        w.writeheader()
        for rec in table:
            w.writerow({**{k: rec.get(k) for k in w.fieldnames}, "overrides": " ".join(rec["overrides"])})


class SweepProgress:
    """A progress bar over a sweep's jobs in the parent (done, failed, total, ETA),
    fed by the records the workers write; quiet in CI and without a terminal."""

    def __init__(self, jobs_dir: Path, total: int, mode: str = "auto"):
        self.jobs_dir, self.total = jobs_dir, total
        self.bar = progress_bar(total, "sweep", mode, unit="job")
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._watch, name="dr-sweep-progress", daemon=True)
        self.thread.start()

    def _count(self) -> tuple[int, int]:
        done = failed = 0
        for p in self.jobs_dir.glob("*.json"):
            try:
                failed += json.loads(p.read_text())["status"] not in ("COMPLETED", "SKIPPED")
                done += 1
            except (OSError, ValueError, KeyError):
                continue  # being written
        return done, failed

    def _watch(self) -> None:
        while not self.stop.wait(1.0):
            done, failed = self._count()
            self.bar.set_postfix(failed=failed, refresh=False)
            self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        done, failed = self._count()
        self.bar.set_postfix(failed=failed, refresh=False)
        self.bar.update(done - self.bar.n)
        self.bar.close()


def _check_sweep_dir(folder: Path) -> None:
    """The sweep's folder can be made and written (Hydra would fail inside its
    launcher), found out without making anything: a refused sweep leaves no folder."""
    existing = next(p for p in [folder, *folder.parents] if p.exists())
    if not existing.is_dir():
        raise ConfigError("hydra.sweep.dir", f"cannot make the sweep's folder {str(folder)!r}: {str(existing)!r} "
                                             "is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        why = "read-only file system" if os.statvfs(existing).f_flag & os.ST_RDONLY else "permission denied"
        raise ConfigError("hydra.sweep.dir", f"cannot write the sweep's folder {str(folder)!r} ({why} at "
                                             f"{str(existing)!r})")


def _check_launcher(config: DictConfig) -> None:
    """joblib's ``n_jobs``: a whole number, not 0 (-1: one per core); never more
    workers than jobs (each is an interpreter of its own), and a warning above the
    machine's cores."""
    launcher = config.hydra.get("launcher")
    n = launcher.get("n_jobs") if launcher is not None else None
    if n is None:
        return
    if isinstance(n, bool) or not isinstance(n, int) or n == 0:
        raise ConfigError("hydra.launcher.n_jobs", f"must be a whole number of workers >= 1 (or -1: one per core), got {n!r}")
    try:
        jobs = len(expand_sweep(list(config.hydra.overrides.task)))
    except HydraException:  # a sweeper plugin's sweep: its size is its own
        return
    cores = os.cpu_count() or 1
    want = cores if n < 0 else n
    if want > jobs:
        with read_write(config.hydra), open_dict(config.hydra):  # the launcher is made from it after this callback
            config.hydra.launcher.n_jobs = jobs
        want = jobs
    if want > cores:
        print(f"warning: hydra.launcher.n_jobs={n} starts {want} workers on {cores} cores; each job then runs "
              f"slower, the sweep no faster", file=sys.stderr)


MAX_PRECHECKED = 24  # jobs composed in the parent: a 5000-seed sweep must not wait for 5000 compositions


def compose_each(config: DictConfig) -> None:
    """Check, as the launcher and the job will, that every job composes (a misspelt
    option or key, a value of the wrong type: config/jobs.py), and validate one job for
    each value of each swept key (a value out of its range), at most MAX_PRECHECKED of
    them. A job that does not compose raises HydraException here, in the parent, before
    the store is touched or a worker starts; so does ConfigError when every validated
    one is invalid (an empty experiment name). A value that is invalid alone fails
    alone, in its own job, and the others run."""
    try:
        jobs = expand_sweep(list(config.hydra.overrides.task))
    except HydraException:  # a sweeper plugin's sweep: its jobs compose as it makes them
        return
    seen, chosen = set(), []
    for job in jobs:
        if not seen.issuperset(job):
            chosen.append(job)
            seen.update(job)
    loader = GlobalHydra.instance().config_loader()
    check_jobs_compose(loader, config, jobs)  # every job, before the store is touched
    configs = JobConfigs(loader, config)
    refused = []
    for job in chosen[:MAX_PRECHECKED]:
        try:
            cfg = configs(job)
            strict_bools(job, cfg)
            check(cfg)  # validated as the job will
        except ConfigError as e:
            refused.append(e)
    if refused and len(refused) == len(chosen[:MAX_PRECHECKED]):
        raise refused[0]  # no job would run: the sweep is refused in the parent (a bad value alone fails alone)


def expand_sweep(overrides: list[str]) -> list[list[str]]:
    """The jobs a sweep's overrides expand to, in the order Hydra's basic sweeper runs
    them: the product of each key's values, the first key slowest; a key given twice
    keeps its first place and its last values (tests/test_layers.py holds this to
    Hydra's own expansion). A sweep the basic sweeper cannot expand (a range to
    sample, for a sweeper plugin) raises HydraException, as that sweeper does."""
    by_key: dict[str, list[str]] = {}
    for o in OverridesParser.create().parse_overrides(overrides):
        key = o.get_key_element()
        if not o.is_sweep_override():
            by_key[key] = [f"{key}={o.get_value_element_as_str()}"]
        elif o.is_discrete_sweep():
            by_key[key] = [f"{key}={v}" for v in o.sweep_string_iterator()]
        else:  # an interval to sample: for a sweeper plugin, not the basic one
            raise HydraException(f"BasicSweeper does not support sweep type : {o.value_type.name}")
    return [list(job) for job in itertools.product(*by_key.values())]


MAX_PRINTED = 20  # rows of a sweep's table and failures printed; summary.md holds them all


def _job_record(path: Path) -> dict | None:
    """A job's record; one that is empty or damaged (a full disk) is a failed job."""
    try:
        record = json.loads(path.read_text())
        if isinstance(record, dict) and isinstance(record.get("num"), int) and "status" in record:
            return record
        problem = "it is not a job record"
    except (OSError, ValueError) as e:
        problem = f"{type(e).__name__}: {first_line(e) or 'empty'}"
    if not path.stem.isdigit():
        return None
    return {"num": int(path.stem), "overrides": [], "status": "FAILED",
            "error": f"its record {path} cannot be read ({problem}; a full disk?)"}


def summarize_sweep(sweep_dir: str, interrupted: bool = False, refused: bool = False) -> list[dict]:
    """Print the sweep's table (every job: overrides, status, final G, wall time; the
    mean per reward) and which jobs failed or never finished (a killed worker stops
    the rest of its batch); write it to the sweep folder as ``summary.md`` and
    ``summary.csv`` and onto the parent run, close that run (KILLED if
    ``interrupted``); return the failed jobs. A sweep ``refused`` before any job ran
    (its error already said why) prints nothing."""
    progress = _PROGRESS.pop(sweep_dir, None)
    if progress is not None:
        progress.close()
    records = {r["num"]: r for r in map(_job_record, (Path(sweep_dir) / JOBS_DIR).glob("*.json")) if r}
    try:
        info = read_sweep_info(sweep_dir) or {}
    except (OSError, ValueError) as e:
        print(f"warning: the sweep's own record in {sweep_dir} cannot be read ({e}); its run is left as it is",
              file=sys.stderr)
        info = {}
    expected = info.get("jobs") or [records[n]["overrides"] for n in sorted(records)]
    bad, table = [], []
    for num, overrides in enumerate(expected):
        rec = records.get(num, {"num": num, "overrides": overrides, "status": "NOT FINISHED",
                                "error": "the job did not finish (its worker died, or the sweep stopped)"})
        if not rec.get("overrides"):
            rec = {**rec, "overrides": overrides}
        table.append(rec)
        if rec["status"] not in ("COMPLETED", "SKIPPED"):
            bad.append(rec)
    text = sweep_table(table)
    skipped = sum(r["status"] == "SKIPPED" for r in table)
    if not refused:
        done = f"{len(table) - len(bad)} of {len(table)} jobs completed" + (
            f" ({skipped} SKIPPED: finished before; force=true reruns them)" if skipped else "")
        shown = text if len(table) <= MAX_PRINTED else (
            sweep_table(table[:MAX_PRINTED]) + f"\n... {len(table) - MAX_PRINTED:,} more jobs: every row is in "
                                               f"{Path(sweep_dir) / 'summary.md'}")
        print(f"\nsweep {sweep_dir}: {done}\n{shown}", flush=True)
    _write_table(Path(sweep_dir), table, text)
    if info.get("parent_run_id"):
        status = "KILLED" if interrupted else "FAILED" if bad else "FINISHED"
        try:
            if info["tracking_uri"].startswith(("http://", "https://")):
                _server_back(info["tracking_uri"], 0.0 if interrupted else SERVER_WAIT_S)
            c = client(info["tracking_uri"])
            if interrupted:
                _close_dead_children(c, info)
            c.log_artifact(info["parent_run_id"], str(Path(sweep_dir) / "summary.md"))
            c.log_artifact(info["parent_run_id"], str(Path(sweep_dir) / "summary.csv"))
            figure = learning_curves(c, table, Path(sweep_dir) / "learning_curves.png", info.get("experiment", ""))
            if figure is not None:  # the parent run's page shows the sweep's result
                c.log_artifact(info["parent_run_id"], str(figure))
            c.set_terminated(info["parent_run_id"], status)
        except Exception as e:  # the store went away during the sweep: say so, report the jobs anyway
            UNCLOSED.append(sweep_dir)
            print(f"warning: could not close the sweep's run {info['parent_run_id']} as {status}: "
                  f"{type(e).__name__}: {first_line(e)}", file=sys.stderr)
    if info.get("parent_run_id") and not refused:
        print(f"the sweep in the MLflow UI: {ui_hint(info['tracking_uri'], info.get('experiment_id'), info['parent_run_id'])}",
              flush=True)
    if bad and not refused:
        lines = [f"{len(bad)} of {len(expected)} jobs failed or did not finish (sweep {sweep_dir}):"]
        lines += [f"  #{j['num']} {without_password(' '.join(j['overrides']))}: {j['status']}: {j['error']}"
                  for j in bad[:MAX_PRINTED]]
        if len(bad) > MAX_PRINTED:
            counts = {}
            for j in bad:
                counts[j["status"]] = counts.get(j["status"], 0) + 1
            lines.append(f"  ... and {len(bad) - MAX_PRINTED:,} more ("
                         + ", ".join(f"{n:,} {k}" for k, n in sorted(counts.items())) + " in all)")
        lines.append("Run the same command again to run just these (finished jobs are skipped).")
        print("\n".join(lines), file=sys.stderr)
    return bad
