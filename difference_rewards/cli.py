"""``dr-train``: the Hydra entry point, a thin wrapper over :class:`Experiment`."""
from __future__ import annotations

import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from .config import register_configs, to_config, validate
from .errors import ConfigError

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("domain", "reward", "learner", "approximator")


def _job_config(cfg: DictConfig) -> DictConfig:
    return OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])


def run_job(cfg: DictConfig):
    """Run one Hydra job: validate, open its MLflow run, run the experiment."""
    from .experiment import Experiment
    from .tracking.callbacks import read_sweep_info
    from .tracking.mlflow_store import RunTracker, client, ensure_experiment, flatten, git_commit
    from .checkpoints import load_state
    from .tracking.preflight import check_store
    from .tracking.resume import config_digest, finished_run, process_tags

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    typed = validate(to_config(cfg))  # before any compute or any record
    job_cfg = _job_config(cfg)
    digest = config_digest(typed)
    state_path = None
    resume_meta = None
    if getattr(typed.learner, "checkpoint_every", 0):
        state_path = Path(typed.state_dir) / f"{digest}.npz"
        if state_path.exists():  # refuses a corrupt or foreign checkpoint right here
            resume_meta = load_state(state_path, digest)[1]
    tracker = None
    if typed.tracking.enabled:
        check_store(typed.tracking.uri)
        choices = {g: str(hc.runtime.choices.get(g)) for g in GROUPS}
        parent = None
        if multirun:
            info = read_sweep_info(str(hc.sweep.dir))
            parent = info["parent_run_id"] if info else None
        container = OmegaConf.to_container(job_cfg, resolve=True)
        store = client(typed.tracking.uri)
        exp_id = ensure_experiment(typed.tracking.uri, typed.tracking.experiment)
        done = finished_run(store, exp_id, digest)
        if done is not None and not typed.force:
            print(f"skipping: this job already finished as run {done.info.run_id} (force=true reruns it)")
            return done.data.metrics.get("G")
        commit = git_commit()
        tags = {
            **choices,
            **process_tags(),
            "config_digest": digest,
            "seed": str(typed.seed),
            "seeds": ",".join(str(typed.seed + j) for j in range(typed.trials)),
            "trials": str(typed.trials),
            "scale": typed.scale,
            "overrides": " ".join(hc.overrides.task),
            "git_commit": commit,
            "mlflow.source.git.commit": commit,
            **{f"label.{k}": str(v) for k, v in typed.labels.items()},
        }
        name = typed.tracking.run_name or f"{choices['domain']}-{choices['reward']}-seed{typed.seed}"
        # with checkpoints, metrics reach MLflow only with each checkpoint, so a
        # resumed run never logs a point twice
        flush_every = 10**9 if state_path is not None else typed.tracking.flush_every
        tracker = RunTracker(typed.tracking.uri, typed.tracking.experiment, name, flush_every)
        old_run = _resumable_run(store, resume_meta)
        if old_run is not None:
            print(f"resuming run {old_run} from its checkpoint at step {resume_meta['step']}")
            tracker.reopen(old_run, resume_meta["rows"], process_tags())
        else:
            if resume_meta is not None:  # its run is gone: start over, keep the file aside
                state_path.replace(state_path.with_name(state_path.name + ".orphaned"))
                print(f"checkpoint {state_path} has no run to continue; starting over")
            tracker.start(flatten(container), tags, parent)
    try:
        result = Experiment(typed, in_worker=multirun, tracker=tracker, state_path=state_path).run()
    except BaseException:
        if tracker is not None:
            tracker.fail(traceback.format_exc())
        raise
    if tracker is not None:
        tracker.finish(OmegaConf.to_yaml(job_cfg, resolve=True), result.state if typed.checkpoint else {}, result.spec)
    if state_path is not None:
        state_path.unlink(missing_ok=True)  # finished: a rerun is skipped by its digest
    return float(result.final("G").mean())


def _resumable_run(store, meta) -> str | None:
    """The interrupted MLflow run a checkpoint belongs to, if it can be continued."""
    if not meta or not meta.get("run_id"):
        return None
    try:
        run = store.get_run(meta["run_id"])
    except Exception:  # deleted, or another store
        return None
    return run.info.run_id if run.info.status != "FINISHED" else None


def _task(cfg: DictConfig):
    from .checkpoints import CheckpointError
    from .tracking.preflight import TrackingStoreError

    try:
        return run_job(cfg)
    except (ConfigError, TrackingStoreError, CheckpointError) as e:
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            raise
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def main() -> None:
    """dr-train. A sweep runs every job even when some fail; it then names the failed
    jobs and exits non-zero."""
    from .tracking.callbacks import ACTIVE_SWEEPS, summarize_sweep

    register_configs()
    code = 0
    try:
        hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(_task)()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    failed = [f for sweep in ACTIVE_SWEEPS for f in summarize_sweep(sweep)]
    if failed and not code:
        code = 1
    sys.exit(code)


if __name__ == "__main__":
    main()
