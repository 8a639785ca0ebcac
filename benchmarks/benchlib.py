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


# one dependent multiply-add per iteration: its time is the core's FMA latency (4 cycles
# on x86 since Skylake) at the clock this machine gives us right now
_CLOCK_C = r"""
#include <stdio.h>
#include <time.h>
int main(void) {
    volatile float seed = 1.0f;
    float a = seed;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long i = 0; i < 100000000L; i++) a = a * 0.999999f + 1e-7f;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.9f %g\n", (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec), a);
    return 0;
}
"""


def machine_clock() -> str:
    """This machine's speed now, independent of our code: ns per dependent float
    multiply-add (a shared or throttled core shows it as a slower clock)."""
    import os
    import subprocess
    import tempfile

    from difference_rewards.fused.build import compiler

    cc = compiler()
    if cc is None:
        return "machine clock: not measured (no C compiler)"
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = os.path.join(tmp, "clock.c"), os.path.join(tmp, "clock")
        with open(src, "w") as f:
            f.write(_CLOCK_C)
        subprocess.run([cc, "-O2", "-march=native", src, "-o", exe], check=True, capture_output=True)
        seconds = float(subprocess.run([exe], check=True, capture_output=True, text=True).stdout.split()[0])
    ns = seconds / 1e8 * 1e9
    return f"machine clock: {ns:.2f} ns per dependent multiply-add (a 4-cycle FMA at {4 / ns:.2f} GHz)"


def rover_setting_args(doc: str, trials: int, **extra: tuple[type, object]):
    """Parsed ``--rovers``, ``--reward`` and ``--trials`` (default ``trials``), plus the
    ``extra`` options ``name=(type, default)``, for a rover benchmark described by
    ``doc``'s first line; torch then runs on one thread."""
    import argparse

    import torch

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--rovers", type=int, default=10, choices=(10, 100))
    ap.add_argument("--reward", default="approx_difference")
    ap.add_argument("--trials", type=int, default=trials)
    for name, (kind, default) in extra.items():
        ap.add_argument(f"--{name}", type=kind, default=default)
    torch.set_num_threads(1)
    return ap.parse_args()
