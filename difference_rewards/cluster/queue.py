"""The state of SLURM jobs, read from ``squeue`` where the cluster keeps no accounting.

submitit asks ``sacct`` on every poll. A cluster without ``slurmdbd`` (common on a small
lab cluster) answers "Slurm accounting storage is disabled"; submitit then logs a warning
per poll and never learns that a job was cancelled, so a sweep waits for it forever.
The controller itself still knows every job until ``MinJobAge`` (300 s by default) after
it ends, which ``squeue --states=all`` reports; a job it no longer knows has left the
queue, and it is done (its result file, if it wrote one, says how it went).
"""
from __future__ import annotations

import logging
import subprocess
import time

from submitit.slurm.slurm import SlurmInfoWatcher

log = logging.getLogger(__name__)
HEADER = "JobID|State|NodeList"
GONE = "GONE"  # no longer known to the controller


def accounting_enabled() -> bool:
    """Whether ``sacct`` can answer: the controller's AccountingStorageType is not none."""
    try:
        out = subprocess.run(["scontrol", "show", "config"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.TimeoutExpired):
        return True  # cannot tell: leave submitit's own sacct polling
    for line in out.splitlines():
        key, _, value = line.partition("=")
        if key.strip() == "AccountingStorageType":
            return value.strip() != "accounting_storage/none"
    return True


class QueueWatcher(SlurmInfoWatcher):
    """submitit's watcher of SLURM jobs, asking ``squeue`` instead of ``sacct`` when the
    cluster keeps no accounting; a failing poll is reported once per distinct error."""

    def __init__(self, delay_s: int = 15) -> None:
        super().__init__(delay_s=delay_s)
        self._sacct: bool | None = None
        self._reported: set[str] = set()

    def _unfinished(self) -> set[str]:
        return self._registered - self._finished

    def _make_command(self) -> list[str] | None:
        if self._sacct is None:
            self._sacct = accounting_enabled()
        if self._sacct:
            return super()._make_command()
        ids = sorted({x.split("_")[0] for x in self._unfinished()})
        return ["squeue", "--noheader", "--states=all", "--format=%i|%T|%N", f"--jobs={','.join(ids)}"] if ids else None

    def update(self) -> None:
        command = self._make_command()
        if command is None:
            return
        self._num_calls += 1
        try:
            proc = subprocess.run(command, capture_output=True, text=True, timeout=120)
            failed = "" if proc.returncode == 0 else (proc.stderr.strip() or f"exit code {proc.returncode}")
        except (OSError, subprocess.TimeoutExpired) as e:
            proc, failed = None, str(e)
        if not failed:
            seen = self.read_info(proc.stdout if self._sacct else f"{HEADER}\n{proc.stdout}")
            self._info_dict.update(seen)
            if not self._sacct:
                self._mark_gone(seen)
        elif not self._sacct and "Invalid job id" in failed:
            self._mark_gone({})  # none of them is known any more
        elif failed not in self._reported:
            self._reported.add(failed)
            log.warning("%s failed (%s); job states are unknown until it answers", command[0], failed.splitlines()[-1])
        self._last_status_check = time.time()
        for job_id in self._unfinished():
            if self.is_done(job_id, mode="cache"):
                self._finished.add(job_id)

    def _mark_gone(self, seen: dict) -> None:
        """Jobs squeue listed no longer: they have left the queue."""
        for job_id in self._unfinished() - set(seen):
            self._info_dict[job_id] = {"JobID": job_id, "State": GONE}
