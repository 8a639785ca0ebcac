"""Resuming sweeps: which runs already hold a job's result, and which died.

A job is identified by the digest of its resolved config (``config.digest``).
Re-running a sweep skips each job whose digest already has a FINISHED run; runs left
RUNNING by a process that no longer exists (killed with SIGKILL, say) are marked KILLED.
"""
from __future__ import annotations

import os
import socket


def process_tags() -> dict[str, str]:
    """Who runs a run: lets a later start tell a live run from a dead one (the start
    time tells a reused pid from the original process)."""
    return {"host": socket.gethostname(), "pid": str(os.getpid()), "pid_start": pid_start(os.getpid()) or ""}


def pid_start(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot, from /proc), or None."""
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]  # field 22, counted after the command name


def alive(pid: int, start: str | None = None) -> bool:
    """Whether process ``pid`` exists on this host (and, given ``start``, is the
    process that started then, not a later one that got its pid)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    now = pid_start(pid)
    return not (start and now and now != start)


def mark_dead_runs(client, runs) -> int:
    """Mark KILLED every RUNNING run of this host whose process is gone; return the count."""
    host, n = socket.gethostname(), 0
    for run in runs:
        tags = run.data.tags
        if run.info.status != "RUNNING" or tags.get("host") != host or not tags.get("pid", "").isdigit():
            continue
        if not alive(int(tags["pid"]), tags.get("pid_start")):
            client.set_tag(run.info.run_id, "killed_detected", "process gone at next start")
            client.set_terminated(run.info.run_id, "KILLED")
            n += 1
    return n


def finished_run(client, experiment_id: str, digest: str):
    """A FINISHED run with this config digest, after marking dead runs of it KILLED."""
    runs = client.search_runs([experiment_id], filter_string=f"tags.config_digest = '{digest}'")
    mark_dead_runs(client, runs)
    done = [r for r in runs if r.info.status == "FINISHED"]
    return done[0] if done else None
