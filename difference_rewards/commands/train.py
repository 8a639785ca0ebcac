"""``dr-train``: the Hydra entry point, a thin wrapper over :func:`runtime.job.run_job`.

A sweep runs every job even when some fail; it then names the failed jobs and exits
non-zero. Every error ends in one line (``HYDRA_FULL_ERROR=1`` shows the traceback):
a bad config or an unusable store exits 2, a failed run 1.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from ..config import ConfigError, register_configs
from ..config.resources import conf_dir
from .errors import first_line, report_hydra_errors


def _task(cfg: DictConfig):
    from ..runtime.checkpoints import CheckpointError
    from ..runtime.job import JobFailure, LeaseError, run_job
    from ..runtime.orphans import PARENT_GONE, watch_parent
    from ..tracking.preflight import TrackingStoreError

    hc = HydraConfig.get()
    worker = hc.mode == RunMode.MULTIRUN and os.getppid() == int(os.environ.get(PARENT_ENV, "-1"))
    if worker:
        watch_parent()  # a joblib worker of this dr-train: it ends with its parent
    on_slurm = os.environ.get("SUBMITIT_EXECUTOR") == "slurm"
    if on_slurm:  # scancel, scontrol requeue and preemption send SIGTERM (submitit ignores it)
        import signal

        signal.signal(signal.SIGTERM, _terminate)
    try:
        return run_job(cfg, hc)
    except KeyboardInterrupt:
        if PARENT_GONE.is_set():
            os._exit(1)  # an orphan: its run is closed KILLED; nobody is left to report to
        if on_slurm:  # run closed KILLED, checkpoint kept; exit with no result file, so that the
            # sweep waits for a requeued job and reports a cancelled one as SLURM ended it
            print("dr-train: SIGTERM from SLURM; job stopped (its run, if open, closed KILLED; checkpoints kept)",
                  file=sys.stderr, flush=True)
            os._exit(143)
        if worker:  # Ctrl-C reached the whole process group: the parent reports it, once
            return JobFailure("interrupted")
        raise
    except (ConfigError, TrackingStoreError, CheckpointError, LeaseError) as e:
        message, code = str(e), 2
    except Exception as e:  # the run is closed FAILED with the traceback (run_job)
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        message, code = f"the job failed: {type(e).__name__}: {first_line(e)}", 1
    if hc.mode != RunMode.MULTIRUN:
        print(f"error: {message}", file=sys.stderr)
        if code == 2:
            _remove_run_dir(hc)
        sys.exit(code)
    # returned, not raised: Hydra's sweeper re-raises a failed job's exception once its
    # batch ends, which stops the sweep with a traceback and loses the later batches
    print(f"job #{hc.job.num} ({' '.join(hc.overrides.task)}): error: {message}", file=sys.stderr)
    return JobFailure(message)


def _remove_run_dir(hc) -> None:
    """A refused run leaves nothing: Hydra made its output folder (``.hydra/`` and the
    job's log) before the task could refuse; remove it, and its parents once empty."""
    import shutil

    out = Path(str(hc.runtime.output_dir))
    if not out.is_dir() or not {p.name for p in out.iterdir()} <= {".hydra", f"{hc.job.name}.log"}:
        return  # something else is in there: leave it
    shutil.rmtree(out, ignore_errors=True)
    for parent in out.parents:
        if parent == Path.cwd() or not parent.is_dir() or any(parent.iterdir()):
            break
        parent.rmdir()


PARENT_ENV = "DR_TRAIN_PID"  # the dr-train process, as its workers see it


def _terminate(signum, frame):
    from ..runtime.interrupts import interrupt

    interrupt(KeyboardInterrupt())  # SIGTERM ends dr-train as Ctrl-C does: runs closed KILLED, one line


def main() -> None:
    import signal

    from ..runtime.interrupts import hold_ctrl_c
    from ..tracking.callbacks import ACTIVE_SWEEPS, summarize_sweep

    signal.signal(signal.SIGTERM, _terminate)
    hold_ctrl_c()  # Ctrl-C, like SIGTERM, waits for a store call in progress
    os.environ[PARENT_ENV] = str(os.getpid())
    # the resource tracker's note on semaphores of workers stopped by an interrupt is noise
    os.environ.setdefault("PYTHONWARNINGS", "ignore:resource_tracker:UserWarning")
    report_hydra_errors()

    try:
        register_configs()
    except ConfigError as e:  # a plugin that does not import
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    _warn_shadowed(sys.argv[1:])
    code, interrupted = 0, False
    try:
        hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")(_task)()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    except KeyboardInterrupt:
        code, interrupted = 130, True
    failed = [f for sweep in ACTIVE_SWEEPS for f in summarize_sweep(sweep, interrupted, refused=code == 2)]
    from ..cluster.launch import LEFT_RUNNING

    if interrupted and not LEFT_RUNNING:  # (a SLURM sweep's jobs go on: the launcher said so)
        print("dr-train: interrupted; the runs it had open are closed KILLED (checkpoints kept). "
              "Run the same command again to continue.", file=sys.stderr)
    if failed and not code:
        code = 1
    sys.exit(code)


def _warn_shadowed(argv: list[str]) -> None:
    """Say which files of a user's --config-dir are ignored for having a shipped name."""
    from ..config.resources import shadowed

    dirs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--config-dir", "-cd")]
    dirs += [a.split("=", 1)[1] for a in argv if a.startswith("--config-dir=")]
    for d in dirs:
        for name in shadowed(d):
            print(f"warning: {d}/{name} has the name of a shipped config, which Hydra reads first, so yours "
                  f"is ignored; give it a new name (for example conf/experiment/my_{Path(name).stem}.yaml)",
                  file=sys.stderr)


if __name__ == "__main__":
    main()
