"""Helpers of the benchmarks: a figure's rewards and trials, from its sweep spec; one benchmark
function run in several processes at once, timed over the same interval."""
from __future__ import annotations

import multiprocessing as mp


def figure(name: str) -> tuple[list[str], int]:
    """The rewards and the paper's trials per reward of sweep ``name`` (sweeps/<name>.yaml):
    what a projection of that figure counts (plugin rewards such as the fitness critic
    are not in the paper's figures)."""
    from difference_rewards.commands.sweep import load_spec

    spec = load_spec(name)
    return list(spec["rewards"]), int(spec["paper_trials"])


def _worker(fn, warmup_args, args, barrier, queue):
    fn(*warmup_args)  # imports, allocations, caches
    barrier.wait()
    queue.put(fn(*args))


def concurrent_total(fn, warmup_args: tuple, args: tuple, n_proc: int = 2) -> float:
    """Sum of ``fn(*args)`` (a rate) over ``n_proc`` processes started together."""
    ctx = mp.get_context("spawn")
    q, barrier = ctx.Queue(), ctx.Barrier(n_proc)
    procs = [ctx.Process(target=_worker, args=(fn, warmup_args, args, barrier, q)) for _ in range(n_proc)]
    for p in procs:
        p.start()
    rates = [q.get() for _ in procs]
    for p in procs:
        p.join()
    return sum(rates)
