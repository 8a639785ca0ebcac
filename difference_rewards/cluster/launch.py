"""Submit a sweep through submitit and wait for every job, whatever becomes of each.

Hydra's submitit launcher returns ``[job.results()[0] for job in jobs]``: the first job
SLURM ends without a result (``scancel``, a lost node, a time limit hit too often) raises
there, and the sweep stops waiting for the others while they still run. Here each job's
end is collected on its own: a lost job is recorded in the sweep's summary with the state
SLURM gave it and the path of its log, and a rerun of the same command runs it again,
from its checkpoint when it had one.
"""
from __future__ import annotations

import json
import logging
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, filter_overrides
from omegaconf import OmegaConf

from ..base.errors import BadInput, first_line
from ..runtime.sweep import JOBS_DIR, JobFailure

log = logging.getLogger(__name__)
POLL_S = 1.0
RESULT_LAG_S = 15.0  # how long a finished job's result file may take to appear (NFS)
LEFT_RUNNING: list[str] = []  # SLURM jobs this process stopped waiting for (Ctrl-C): they go on


class LaunchError(BadInput):
    """The cluster refused the sweep (sbatch failed): nothing was submitted."""


def _executor(cluster: str, params: dict[str, Any]):
    """A submitit executor for ``cluster`` with the launcher config's parameters, named as
    submitit wants them (the queue-wide ones bare, the others prefixed by the cluster)."""
    import submitit  # submitit and its Hydra plugin: 80 ms, for cluster sweeps only (dr-train imports this module)
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf

    params = dict(params)
    init = {"folder": params.pop("submitit_folder")}
    if "max_num_timeout" in params:
        init[f"{cluster}_max_num_timeout"] = params.pop("max_num_timeout")
    executor = submitit.AutoExecutor(cluster=cluster, **init)
    shared = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in shared else f"{cluster}_{k}": v for k, v in params.items()})
    return executor


def launch(launcher, cluster: str, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> list:
    """Run ``launcher`` (a Hydra submitit launcher, set up) over the jobs; one JobReturn each."""
    if cluster == "slurm":
        from submitit.slurm.slurm import SlurmJob  # submitit: as in _executor

        from .queue import QueueWatcher  # submitit, as above

        if not isinstance(SlurmJob.watcher, QueueWatcher):
            SlurmJob.watcher = QueueWatcher()  # shared by all of submitit's SLURM jobs
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    executor = _executor(cluster, launcher.params)
    nums = list(range(initial_job_idx, initial_job_idx + len(job_overrides)))
    for num, overrides in zip(nums, job_overrides):
        log.info(f"\t#{num} : {' '.join(filter_overrides(overrides))}")
    calls = [(list(o), "hydra.sweep.dir", n, f"job_id_for_{n}", Singleton.get_state())
             for n, o in zip(nums, job_overrides)]
    try:
        jobs = executor.map_array(launcher, *zip(*calls))
    except Exception as e:  # sbatch refused: say what it said, in one line
        said = [s for s in str(e).splitlines() if "error:" in s or "fatal:" in s]
        raise LaunchError(f"{cluster}: the sweep was not submitted: {(said[-1] if said else first_line(e)).strip()}") from None
    log.info(f"{cluster}: submitted {len(jobs)} job(s) as {jobs[0].job_id.split('_')[0]}; logs in {jobs[0].paths.folder.parent}")
    try:  # one job at a time: the sweep ends when all have, and a poll stats one result file
        for job in jobs:
            while not job.done():
                time.sleep(POLL_S)
    except KeyboardInterrupt:  # the jobs are the cluster's: stopping to wait does not stop them
        if cluster == "slurm":
            array = jobs[0].job_id.split("_")[0]
            LEFT_RUNNING.append(array)
            left = sum(not j.paths.result_pickle.exists() for j in jobs)
            print(f"dr-train: stopped waiting; {left} job(s) of SLURM job {array} go on "
                  f"(scancel {array} stops them; the same command again skips the finished ones)",
                  file=sys.stderr, flush=True)
        raise
    # a shared filesystem can show a result file late: wait once (not per job) for those of
    # jobs that may have written one; a cancelled, failed or timed-out job wrote none
    deadline = time.monotonic() + RESULT_LAG_S
    while time.monotonic() < deadline and any(_may_have_result(j, cluster) for j in jobs):
        time.sleep(POLL_S)
    return [_outcome(j, list(o), n, sweep_dir, cluster) for j, o, n in zip(jobs, job_overrides, nums)]


def _state(job, cluster: str) -> str:
    """The job's last known state, its first word ("CANCELLED by 0" -> "CANCELLED")."""
    if cluster != "slurm":
        return "UNKNOWN"
    return job.watcher.get_state(job.job_id, mode="cache").split()[0]


def _may_have_result(job, cluster: str) -> bool:
    from .queue import GONE  # submitit, as in _executor

    return not job.paths.result_pickle.exists() and _state(job, cluster) in ("COMPLETED", "UNKNOWN", GONE)


def _outcome(job, overrides: list[str], num: int, sweep_dir: Path, cluster: str):
    """The job's own JobReturn, or one saying how it was lost (also in the sweep's records)."""
    if not job.paths.result_pickle.exists():  # it wrote no result: the cluster ended it
        state = _state(job, cluster)
        state = "FAILED" if state in ("UNKNOWN", "COMPLETED") else state
        error = f"{cluster} ended job {job.job_id} ({state}) before it returned; its log: {job.paths.stderr}"
    else:
        try:
            return job.results()[0]
        except Exception as e:  # it raised outside the task (the task itself returns its failures)
            state = "FAILED"
            error = f"{cluster} job {job.job_id}: {type(e).__name__}: {first_line(e)}; its log: {job.paths.stderr}"
    record = sweep_dir / JOBS_DIR / f"{num}.json"
    if record.parent.is_dir() and not record.exists():  # the job wrote none: it never reached its end
        record.write_text(json.dumps({"num": num, "overrides": overrides, "status": state, "error": error}))
    return JobReturn(overrides=overrides, status=JobStatus.COMPLETED, _return_value=JobFailure(error))
