"""One dr-train job, from its composed config to its recorded result.

The order matters: validate everything (and refuse a corrupt checkpoint) before any
record is written; skip a job whose config already FINISHED; continue a job's own
interrupted run from its checkpoint, or open a new run; then train, and close the
run FINISHED, or FAILED with the traceback.
"""
from __future__ import annotations

import hashlib
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ..config import Config, to_config, trial_seeds, validate
from .checkpoints import load_state
from .lease import LeaseError, lease

__all__ = ["Job", "JobFailure", "LeaseError", "prepare", "run_job"]

GROUPS = ("domain", "reward", "learner", "approximator")


@dataclass(frozen=True)
class JobFailure:
    """What a sweep job returns when it fails, with the one-line reason."""

    error: str


@dataclass
class Job:
    """A validated job: typed config, the config it was composed as, its digest, and
    where its full-state checkpoint lives (None without ``learner.checkpoint_every``)."""

    cfg: Config
    composed: DictConfig
    digest: str
    state_path: Path | None
    resume_meta: dict | None


def prepare(cfg: DictConfig) -> Job:
    """Validate a composed config and read any checkpoint it left: no record yet."""
    from ..tracking.resume import config_digest

    typed = validate(to_config(cfg))
    composed = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    digest = config_digest(typed)
    state_path, meta = None, None
    if getattr(typed.learner, "checkpoint_every", 0):
        state_path = Path(typed.state_dir) / f"{digest}.npz"
        if state_path.exists():  # refuses a corrupt or foreign checkpoint right here
            meta = load_state(state_path, digest)[1]
    return Job(typed, composed, digest, state_path, meta)


def run_job(cfg: DictConfig, hydra_cfg) -> float | None:
    """Run one job of dr-train (``hydra_cfg``: its HydraConfig); return its final mean G."""
    from hydra.types import RunMode

    job = prepare(cfg)
    t = job.cfg.tracking
    # one holder per job and store: a second process (an orphaned worker, a concurrent sweep) refuses it
    key = hashlib.sha256(f"{job.digest}\0{t.uri}\0{t.experiment}".encode()).hexdigest()
    with lease(job.cfg.state_dir, key, job.digest):
        return _run(job, hydra_cfg, hydra_cfg.mode == RunMode.MULTIRUN)


def _run(job: Job, hydra_cfg, multirun: bool) -> float | None:
    from ..experiment import Experiment
    from .summary import run_summary

    started = time.monotonic()
    tracker = new_tracker(job) if job.cfg.tracking.enabled else None
    # opening the run is inside the guard: an interrupt while its tags and params are
    # being written (a sweep killed just after its runs appear) still closes it KILLED
    try:
        finished = open_run(job, hydra_cfg, multirun, tracker) if tracker is not None else None
        if finished is not None:
            print(f"skipping: this job already finished as run {finished.info.run_id} (force=true reruns it)")
            if job.resume_meta is not None and job.resume_meta.get("run_id") == finished.info.run_id:
                job.state_path.unlink(missing_ok=True)  # a kill after the run closed left its checkpoint
            return finished.data.metrics.get("G")
        result = Experiment(job.cfg, in_worker=multirun, tracker=tracker, state_path=job.state_path).run()
    except BaseException as e:
        if tracker is not None:  # Ctrl-C, SIGTERM, a dead parent, submitit's requeue (SystemExit): KILLED
            tracker.fail(traceback.format_exc(), "KILLED" if isinstance(e, (KeyboardInterrupt, SystemExit)) else "FAILED")
        raise
    if tracker is not None:
        state = result.state if job.cfg.checkpoint else {}
        tracker.finish(OmegaConf.to_yaml(job.composed, resolve=True), state, result.spec)
    if job.state_path is not None:
        job.state_path.unlink(missing_ok=True)  # finished: a rerun is skipped by its digest
    if not multirun:  # a sweep's workers stay quiet: the sweep prints its table
        t = job.cfg.tracking
        fresh = job.cfg.measure.selection_at == "fresh"
        when = {k: "fresh" for k in result.measured if fresh and k.startswith("selection/")}
        print(run_summary(tracker.run_name if tracker else "untracked", getattr(tracker, "run_id", None),
                          {**{k: result.final(k) for k in result.curve}, **result.measured}, result.seeds, time.monotonic() - started,
                          t.uri if tracker else None, getattr(tracker, "experiment_id", None), result.engine,
                          result.threads, when), flush=True)
    return float(result.final("G").mean())


def new_tracker(job: Job):
    """The job's RunTracker, before it has a run (no store access yet)."""
    from ..tracking.mlflow_store import RunTracker

    t = job.cfg.tracking
    # with checkpoints, metrics reach MLflow only with each checkpoint, so a resumed
    # run never logs a point twice
    flush_every = 10**9 if job.state_path is not None else t.flush_every
    return RunTracker(t.uri, t.experiment, "", flush_every, checkpointed=job.state_path is not None)


def open_run(job: Job, hydra_cfg, multirun: bool, tracker) -> object | None:
    """Start or reopen ``tracker``'s run; return the earlier run instead when the job finished before."""
    from ..tracking.callbacks import read_sweep_info
    from ..tracking.mlflow_store import client, ensure_experiment, flatten
    from ..tracking.preflight import check_store
    from ..tracking.resume import finished_run, process_tags

    t = job.cfg.tracking
    check_store(t.uri, thorough=not multirun)  # a sweep's parent checked the whole file
    store = client(t.uri)
    experiment_id = ensure_experiment(t.uri, t.experiment)
    done = finished_run(store, experiment_id, job.digest)
    if done is not None and not job.cfg.force:
        return done
    choices = {g: str(hydra_cfg.runtime.choices.get(g)) for g in GROUPS}
    tracker.run_name = t.run_name or f"{choices['domain']}-{choices['reward']}-seed{job.cfg.seed}"
    old_run = _resumable_run(store, job.resume_meta, experiment_id)
    if old_run is not None:
        print(f"resuming run {old_run} from its checkpoint at step {job.resume_meta['step']}")
        tracker.reopen(old_run, job.resume_meta["rows"], process_tags())
        return None
    if job.resume_meta is not None:  # its run is gone: start over, keep the file aside
        job.state_path.replace(job.state_path.with_name(job.state_path.name + ".orphaned"))
        print(f"checkpoint {job.state_path} has no run to continue; starting over")
    parent = None
    if multirun:
        info = read_sweep_info(str(hydra_cfg.sweep.dir))
        parent = info["parent_run_id"] if info else None
    container = OmegaConf.to_container(job.composed, resolve=True)
    tracker.start(flatten(container), run_tags(job, choices, " ".join(hydra_cfg.overrides.task)), parent)
    return None


def run_tags(job: Job, choices: dict[str, str], overrides: str) -> dict[str, str]:
    """The tags a job's run carries: options, seeds, scale, overrides, code version."""
    from ..tracking.mlflow_store import code_version
    from ..tracking.resume import process_tags

    cfg, commit = job.cfg, code_version()
    return {
        **choices,
        **process_tags(),
        "config_digest": job.digest,
        "seed": str(cfg.seed),
        "seeds": ",".join(str(s) for s in trial_seeds(cfg)),
        "trials": str(cfg.trials),
        "scale": cfg.scale,
        "overrides": overrides,
        "git_commit": commit,
        "mlflow.source.git.commit": commit,
        **{f"label.{k}": str(v) for k, v in cfg.labels.items()},
    }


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
