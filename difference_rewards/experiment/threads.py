"""How many threads a torch job's learner runs on: chosen by measurement.

A joblib worker has one core (the sweep runs one job per core). A single run with
the fused kernel runs it on one thread, as the kernel is single-threaded and the
torch work between its calls is too small to split. Otherwise the run times a
few generations of a throwaway copy of its learner on one thread and on torch's
default, and keeps the faster: with another busy process on the machine the
default's threads contend with it (205 generations of 10 rovers: 23.2 s on two
threads against 10.3 s on one), on a quiet machine two threads can win slightly.
"""
from __future__ import annotations

import time

import torch

TRIAL_GENERATIONS = 2  # timed per thread count, after one untimed warm-up
MIN_BUDGET = 100  # shorter runs take one thread without measuring


def choose(build_learner, learner, in_worker: bool, budget: int) -> tuple[int, str]:
    """``(threads, why)``; ``build_learner()`` gives a fresh learner to time."""
    if in_worker:
        return 1, "one core per sweep worker"
    if getattr(learner, "fused", None) is not None:
        return 1, "the fused kernel is single-threaded"
    if getattr(learner, "device", torch.device("cpu")).type != "cpu":
        return torch.get_num_threads(), "device run"
    default = torch.get_num_threads()
    if default == 1 or budget < MIN_BUDGET:
        return 1, "short run" if default > 1 else "one core"
    timings = {}
    probe = build_learner()
    for n in (1, default):
        torch.set_num_threads(n)
        probe.generation_step()
        t0 = time.perf_counter()
        for _ in range(TRIAL_GENERATIONS):
            probe.generation_step()
        timings[n] = (time.perf_counter() - t0) / TRIAL_GENERATIONS
    best = min(timings, key=timings.get)
    return best, "measured " + ", ".join(f"{n} thread{'s' * (n > 1)} {t * 1e3:.1f} ms/generation" for n, t in timings.items())
