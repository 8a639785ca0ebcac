"""``dr-train``: the Hydra entry point, a thin wrapper over :func:`runtime.job.run_job`.

A sweep runs every job even when some fail; it then names the failed jobs and exits
non-zero. Every error ends in one line (``HYDRA_FULL_ERROR=1`` shows the traceback):
a bad config or an unusable store exits 2, a failed run 1.
"""
from __future__ import annotations

import os
import shutil
import signal
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from hydra.types import RunMode
from omegaconf import DictConfig

from ..base.errors import BadInput, first_line, interrupted_within
from ..base.interrupts import hold_ctrl_c, interrupt
from ..cluster.launch import LEFT_RUNNING
from ..config import ConfigError, register_configs
from ..config.resources import conf_dir, shadowed
from ..config.tracking import without_password
from ..runtime.job import INTERRUPTED, JobFailure, LeaseError, run_job
from ..runtime.orphans import PARENT_GONE, watch_parent
from ..runtime.sweep import ACTIVE_SWEEPS, UNCLOSED, summarize_sweep
from .errors import hydra_one_line, is_bad_input, one_line

PARENT_ENV = "DR_TRAIN_PID"  # the dr-train process, as its workers see it
# Whether the user asked for tracebacks (HYDRA_FULL_ERROR=1), as the jobs see it: run_hydra
# sets HYDRA_FULL_ERROR=1 itself, so that Hydra raises its errors to be told in one line,
# instead of printing a report of its own
TRACEBACKS_ENV = "DR_TRAIN_TRACEBACKS"


def _tracebacks() -> bool:
    return os.environ.get(TRACEBACKS_ENV, os.environ.get("HYDRA_FULL_ERROR", "")) == "1"


def _task(cfg: DictConfig):
    hc = HydraConfig.get()
    worker = hc.mode == RunMode.MULTIRUN and os.getppid() == int(os.environ.get(PARENT_ENV, "-1"))
    if worker:
        watch_parent()  # a joblib worker of this dr-train: it ends with its parent
    on_slurm = os.environ.get("SUBMITIT_EXECUTOR") == "slurm"
    if on_slurm:  # scancel, scontrol requeue and preemption send SIGTERM (submitit ignores it)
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
    except (BadInput, LeaseError) as e:
        message, code = str(e), 2
    except Exception as e:  # the run is closed FAILED with the traceback (run_job)
        if _tracebacks():
            raise
        message, code = f"the job failed: {type(e).__name__}: {first_line(e)}", 1
    if hc.mode != RunMode.MULTIRUN:
        print(f"error: {message}", file=sys.stderr)
        if code == 2:
            _remove_run_dir(hc)
        sys.exit(code)
    # returned, not raised: Hydra's sweeper re-raises a failed job's exception once its
    # batch ends, which stops the sweep with a traceback and loses the later batches
    print(f"job #{hc.job.num} ({without_password(' '.join(hc.overrides.task))}): error: {message}", file=sys.stderr)
    return JobFailure(message)


def _remove_run_dir(hc) -> None:
    """A refused run leaves nothing: Hydra made its output folder (``.hydra/`` and the
    job's log) before the task could refuse; remove it, and its parents once empty."""
    out = Path(str(hc.runtime.output_dir))
    if not out.is_dir() or not {p.name for p in out.iterdir()} <= {".hydra", f"{hc.job.name}.log"}:
        return  # something else is in there: leave it
    shutil.rmtree(out, ignore_errors=True)
    for parent in out.parents:
        if parent == Path.cwd() or not parent.is_dir() or any(parent.iterdir()):
            break
        parent.rmdir()


def _terminate(signum, frame):
    interrupt(KeyboardInterrupt())  # SIGTERM ends dr-train as Ctrl-C does: runs closed KILLED, one line


def main() -> None:
    signal.signal(signal.SIGTERM, _terminate)
    hold_ctrl_c()  # Ctrl-C, like SIGTERM, waits for a store call in progress
    os.environ[PARENT_ENV] = str(os.getpid())
    # the resource tracker's note on semaphores of workers stopped by an interrupt is noise
    os.environ.setdefault("PYTHONWARNINGS", "ignore:resource_tracker:UserWarning")
    try:
        register_configs()
    except ConfigError as e:  # a plugin that does not import
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    _warn_shadowed(sys.argv[1:])
    code, interrupted = 0, False
    try:
        code = run_hydra(_task)
    except KeyboardInterrupt:
        code, interrupted = 130, True
    try:
        failed = [f for sweep in ACTIVE_SWEEPS for f in summarize_sweep(sweep, interrupted, refused=code == 2)]
    except KeyboardInterrupt:  # a second Ctrl-C or SIGTERM: stop summarizing (summary.md may be missing)
        print("dr-train: interrupted while summarizing the sweep; its runs may be left RUNNING (the next sweep on "
              "the store marks them KILLED)", file=sys.stderr)
        sys.exit(130)
    if interrupted and not LEFT_RUNNING:  # (a SLURM sweep's jobs go on: the launcher said so)
        closed = ("the store could not be reached to close its runs (the next sweep on it marks them KILLED)"
                  if UNCLOSED else "the runs it had open are closed KILLED")
        print(f"dr-train: interrupted; {closed}. {_rerun_says()}", file=sys.stderr)
    if failed and not code:
        code = 1
    sys.exit(code)


def _rerun_says() -> str:
    """What the same command does next, for the job interrupted here (a sweep's workers
    are other processes: each of its jobs continues from its own checkpoint, if any)."""
    if ACTIVE_SWEEPS or len(INTERRUPTED) != 1:
        return ("Run the same command again to continue: each job continues from its checkpoint "
                "(one is written every checkpoint_seconds), one without a checkpoint starts from the beginning.")
    if INTERRUPTED[0] is None:
        return "No checkpoint was written yet; the same command starts again from the beginning."
    return f"Run the same command again to continue from its checkpoint at step {INTERRUPTED[0]:,}."


def run_hydra(task) -> int:
    """Run ``task`` under ``hydra.main`` with the shipped configs; return the exit code.
    An error Hydra raises (a bad override, an unknown option, a failed composition)
    ends in one line, exit 2 for bad input and 1 otherwise; with tracebacks asked for
    (``HYDRA_FULL_ERROR=1``) it is raised as it is. It runs ``task`` once: Hydra's own
    report, which this replaces, never calls it again."""
    asked = os.environ.get("HYDRA_FULL_ERROR")
    os.environ[TRACEBACKS_ENV] = "1" if asked == "1" else "0"  # the jobs (workers too) read it
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra's documented switch: its errors reach us, not its report
    try:
        hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")(task)()
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 1
    except Exception as e:
        if interrupted_within(e):  # Ctrl-C landed in a library's cleanup: still an interrupt (exit 130)
            raise KeyboardInterrupt from e
        if asked == "1":
            raise
        if isinstance(e, HydraException) or is_bad_input(e):
            print(f"error: {hydra_one_line(e) if isinstance(e, HydraException) else one_line(e)}", file=sys.stderr)
            return 2
        print(f"error: {one_line(e)} (HYDRA_FULL_ERROR=1 shows the traceback)", file=sys.stderr)
        return 1
    finally:
        os.environ.pop(TRACEBACKS_ENV, None)
        if asked is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = asked
    return 0


def _warn_shadowed(argv: list[str]) -> None:
    """Say which files of a user's --config-dir are ignored for having a shipped name."""
    dirs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--config-dir", "-cd")]
    dirs += [a.split("=", 1)[1] for a in argv if a.startswith("--config-dir=")]
    for d in dirs:
        for name in shadowed(d):
            print(f"warning: {d}/{name} has the name of a shipped config, which Hydra reads first, so yours "
                  f"is ignored; give it a new name (for example conf/experiment/my_{Path(name).stem}.yaml)",
                  file=sys.stderr)


if __name__ == "__main__":
    main()
