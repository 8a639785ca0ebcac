"""Resuming sweeps: which runs already hold a job's result, and which died.

A job is identified by the digest of its resolved config (everything that decides
its result: domain, reward, learner, approximator, seed, trials, scale, ...; not
where it is recorded nor how progress shows). Re-running a sweep skips each job whose
digest already has a FINISHED run; runs left RUNNING by a process that no longer
exists (killed with SIGKILL, say) are marked KILLED.
"""
from __future__ import annotations

import hashlib
import json
import os
import socket

# Top-level keys that do not change a job's result.
NOT_IN_DIGEST = ("tracking", "progress", "labels", "force", "state_dir")
# Options added after runs were recorded, with the value that reproduces those runs:
# at that value they stay out of the digest, so an earlier finished run still counts.
ADDED_LATER = {"learner": {"action_noise": 0.0}, "measure": {"selection_at": "final"}}


def config_digest(cfg) -> str:
    """sha256 of the result-deciding part of a job's config (a typed Config)."""
    from omegaconf import OmegaConf

    container = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    kept = {k: v for k, v in container.items() if k not in NOT_IN_DIGEST}
    # how the learner computes (fused C or eager torch), not what: a finished run
    # counts whichever engine ran it, and a checkpoint continues on either
    if isinstance(kept.get("learner"), dict):
        kept["learner"] = {k: v for k, v in kept["learner"].items() if k != "engine"}
    for group, defaults in ADDED_LATER.items():
        if isinstance(kept.get(group), dict):
            kept[group] = {k: v for k, v in kept[group].items() if k not in defaults or v != defaults[k]}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:16]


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
