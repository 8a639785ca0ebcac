"""Fault injection for the resilience tests: a job that raises or kills itself.

``DR_INJECT_FAULT=raise@200`` (or ``kill@200``) makes a job raise (or SIGKILL itself)
at its first logged step >= 200; ``DR_FAULT_SEEDS=1,3`` limits it to the jobs of
those seeds.
"""
from __future__ import annotations

import os
import signal

FAULT_ENV = "DR_INJECT_FAULT"
SEEDS_ENV = "DR_FAULT_SEEDS"


def injected_fault(seed: int) -> tuple[str, int] | None:
    """(kind, step) of the fault this job should meet, or None."""
    spec = os.environ.get(FAULT_ENV, "")
    seeds = os.environ.get(SEEDS_ENV)
    if not spec or (seeds and str(seed) not in seeds.split(",")):
        return None
    kind, _, at = spec.partition("@")
    if kind not in ("raise", "kill") or not at.isdigit():
        raise ValueError(f"{FAULT_ENV} must look like raise@<step> or kill@<step>, got {spec!r}")
    return kind, int(at)


def inject(kind: str, step: int) -> None:
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    raise RuntimeError(f"fault injected by {FAULT_ENV} at step {step}")
