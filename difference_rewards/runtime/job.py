"""One dr-train job, from its composed config to its recorded result.

The order matters: validate everything (and refuse a corrupt checkpoint) before any
record is written; skip a job whose config already FINISHED; continue a job's own
interrupted run from its checkpoint, or open a new run; then train, and close the
run FINISHED, or FAILED with the traceback. The config is checked once, in
:func:`prepare`, and travels down as a :class:`~difference_rewards.config.Checked`.
"""
from __future__ import annotations

import hashlib
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from ..config import Checked, check, option
from ..config.compose import strict_bools
from ..experiment import Experiment
from ..experiment.checkpoints import load_state
from ..tracking.mlflow_store import RunTracker
from ..tracking.mlflow_store import client as store_client
from .lease import LeaseError, lease, machine_folder
from .summary import run_summary
from .sweep import JobDone, JobFailure, read_sweep_info

__all__ = ["INTERRUPTED", "Job", "JobFailure", "LeaseError", "prepare", "run_job"]

# The jobs this process saw interrupted: the step a rerun continues from, or None
# where no checkpoint was written yet (the rerun starts from the beginning)
INTERRUPTED: list[int | None] = []

GROUPS = ("domain", "reward", "learner", "approximator")


@dataclass
class Job:
    """A validated job: its checked config (typed, with its digest), the config it was
    composed as, and where its full-state checkpoint lives (None without
    checkpoints: see :func:`resumable`) with that checkpoint's meta, if one is there."""

    checked: Checked
    composed: DictConfig
    state_path: Path | None
    resume_meta: dict | None

    @property
    def cfg(self):
        return self.checked.cfg

    @property
    def digest(self) -> str:
        return self.checked.digest


def prepare(cfg: DictConfig, overrides=()) -> Job:
    """Validate a composed config (and the ``overrides`` it was composed with) and read
    any checkpoint it left: no record yet."""
    strict_bools(overrides, cfg)
    checked = check(cfg)
    composed = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    state_path, meta = None, None
    if resumable(checked.cfg):
        state_path = Path(checked.cfg.state_dir) / f"{checked.digest}.npz"
        if state_path.exists():  # refuses a corrupt or foreign checkpoint right here
            meta = load_state(state_path, checked.digest)[1]
    return Job(checked, composed, state_path, meta)


def resumable(cfg) -> bool:
    """Whether the job keeps a full-state checkpoint: by default it does (every
    ``checkpoint_seconds``), for a learner that can save and reload its state."""
    learner = option("learner", cfg.learner.name).build()
    saves = getattr(cfg.learner, "checkpoint_every", 0) or cfg.checkpoint_seconds > 0
    return bool(saves) and hasattr(learner, "full_state") and hasattr(learner, "load_full_state")


def run_job(cfg: DictConfig, hydra_cfg) -> JobDone:
    """Run one job of dr-train (``hydra_cfg``: its HydraConfig); return how it ended."""
    job = prepare(cfg, hydra_cfg.overrides.task)
    t = job.cfg.tracking
    # one holder per job and store: a second process (an orphaned worker, a concurrent sweep) refuses it
    key = hashlib.sha256(f"{job.digest}\0{t.uri}\0{t.experiment}".encode()).hexdigest()
    with lease(machine_folder() or job.cfg.state_dir, key, job.digest):
        return _run(job, hydra_cfg, hydra_cfg.mode == RunMode.MULTIRUN)


def _run(job: Job, hydra_cfg, multirun: bool) -> JobDone:
    started = time.time()
    tracker = RunTracker.for_job(job.checked, job.state_path is not None) if job.cfg.tracking.enabled else None
    # opening the run is inside the guard: an interrupt while its tags and params are
    # being written (a sweep killed just after its runs appear) still closes it KILLED
    try:
        finished = _open(job, hydra_cfg, multirun, tracker) if tracker is not None else None
        if finished is not None:
            print(f"skipping: this job already finished as run {finished.info.run_id} (force=true reruns it)")
            if job.resume_meta is not None and job.resume_meta.get("run_id") == finished.info.run_id:
                job.state_path.unlink(missing_ok=True)  # a kill after the run closed left its checkpoint
            _adopt(tracker, finished, hydra_cfg, multirun)
            return JobDone(_finished_trials(finished), skipped=True, run_id=finished.info.run_id)
        result = Experiment(job.checked, in_worker=multirun, tracker=tracker, state_path=job.state_path).run()
        if tracker is not None:  # inside the guard: a store that fails here (a full disk) closes the run FAILED
            state = result.state if job.cfg.checkpoint else {}
            tracker.finish(OmegaConf.to_yaml(job.composed, resolve=True), state, result.spec)
    except BaseException as e:
        if isinstance(e, KeyboardInterrupt):
            INTERRUPTED.append(_checkpoint_step(job))
        if tracker is not None:  # Ctrl-C, SIGTERM, a dead parent, submitit's requeue (SystemExit): KILLED
            tracker.fail(traceback.format_exc(), "KILLED" if isinstance(e, (KeyboardInterrupt, SystemExit)) else "FAILED")
        raise
    # the MLflow run's start and end are the job's own: its Duration is this, to the millisecond
    seconds = (tracker.ended_at if tracker is not None and tracker.ended_at else time.time()) - started
    if result.resumed_from is not None:
        seconds = time.time() - started  # this session's part (the run started before the interrupt)
    if job.state_path is not None:
        job.state_path.unlink(missing_ok=True)  # finished: a rerun is skipped by its digest
    if not multirun:  # a sweep's workers stay quiet: the sweep prints its table
        t = job.cfg.tracking
        fresh = job.cfg.measure.selection_at == "fresh"
        when = {k: "fresh" for k in result.measured if fresh and k.startswith("selection/")}
        print(run_summary(tracker.run_name if tracker else "untracked", getattr(tracker, "run_id", None),
                          {**{k: result.final(k) for k in result.curve}, **result.measured}, result.seeds, seconds,
                          t.uri if tracker else None, getattr(tracker, "experiment_id", None), result.engine,
                          result.threads, when), flush=True)
    return JobDone(tuple(float(g) for g in result.final("G").reshape(-1)), seconds=seconds,
                   run_id=getattr(tracker, "run_id", None))


def _adopt(tracker: RunTracker, finished, hydra_cfg, multirun: bool) -> None:
    """A skipped job's run joins this sweep's parent when its own parent is gone (deleted
    in the UI): the rerun's new parent then holds every job, the skipped ones too."""
    info = read_sweep_info(str(hydra_cfg.sweep.dir)) if multirun else None
    old = finished.data.tags.get("mlflow.parentRunId")
    if not info or not info.get("parent_run_id") or old in (None, info["parent_run_id"]):
        return
    c = store_client(tracker.uri)
    try:
        gone = c.get_run(old).info.lifecycle_stage == "deleted"
    except Exception:  # noqa: BLE001 - no such run any more
        gone = True
    if gone:
        c.set_tag(finished.info.run_id, "mlflow.parentRunId", info["parent_run_id"])


def _finished_trials(run) -> tuple[float, ...]:
    """The final G of each trial of an earlier FINISHED run (``G/seed_<s>``, else its mean G)."""
    metrics = run.data.metrics
    per_seed = [v for k, v in sorted(metrics.items()) if k.startswith("G/seed_")]
    return tuple(per_seed) if per_seed else ((metrics["G"],) if "G" in metrics else ())


def _checkpoint_step(job: Job) -> int | None:
    if job.state_path is None or not job.state_path.exists():
        return None
    try:
        return int(load_state(job.state_path, job.digest)[1]["step"])
    except Exception:  # noqa: BLE001 - an interrupt mid-write: the rerun says what it finds
        return None


def _open(job: Job, hydra_cfg, multirun: bool, tracker: RunTracker):
    """Open ``tracker``'s run for the job; return the earlier run instead when the job finished before."""
    choices = {g: str(hydra_cfg.runtime.choices.get(g)) for g in GROUPS}
    info = read_sweep_info(str(hydra_cfg.sweep.dir)) if multirun else None
    opened = tracker.open(
        job.checked,
        run_name=f"{choices['domain']}-{choices['reward']}-seed{job.cfg.seed}",
        params=OmegaConf.to_container(job.composed, resolve=True),
        choices=choices,
        overrides=" ".join(hydra_cfg.overrides.task),
        parent_run_id=info["parent_run_id"] if info else None,
        resume=job.resume_meta,
        thorough=not multirun,  # a sweep's parent checked the whole file
        on_orphaned=lambda: _set_aside(job.state_path),
    )
    return opened.finished


def _set_aside(state_path: Path) -> None:
    """A checkpoint whose run is gone: the job starts over, the file is kept aside."""
    state_path.replace(state_path.with_name(state_path.name + ".orphaned"))
    print(f"checkpoint {state_path} has no run to continue; starting over")
