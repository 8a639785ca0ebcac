"""Batched trials against one trial, per trial-generation, interleaved in one process.

    python benchmarks/batched_trials.py --rovers 10 --reward approx_difference --trials 10
    python benchmarks/batched_trials.py --rovers 100 --rounds 6

Each round runs ``trials`` generations of a one-trial learner, then one generation of a
``trials``-trial learner (CPU time, fused engine, one thread), so both meet the same
machine: this shared machine's speed drifts by 10-30% between whole runs, more than the
gap measured. Prints both per-trial times (medians over rounds) and the batched speedup
(total time and median of the rounds' ratios).
"""
from __future__ import annotations

import gc
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main() -> None:
    from bench_rover import build
    from benchlib import rover_setting_args
    from difference_rewards import Experiment

    a = rover_setting_args(__doc__, 10, rounds=(int, 40))
    one, batched = (Experiment(build(a.rovers, a.reward, t, 5, "cpu")).build()[-1] for t in (1, a.trials))
    if not one.engine == batched.engine == "fused":
        raise SystemExit(f"the fused engine did not run ({one.engine})")
    for _ in range(3):  # warm-up
        one.generation_step(False)
        batched.generation_step(False)
    gc.collect()
    gc.freeze()  # as the learner loop runs (runtime/heap.py)
    t1, tb = [], []
    for _ in range(a.rounds):
        t0 = time.thread_time()
        for _ in range(a.trials):
            one.generation_step(False)
        t_mid = time.thread_time()
        batched.generation_step(False)
        t_end = time.thread_time()
        t1.append((t_mid - t0) / a.trials)
        tb.append((t_end - t_mid) / a.trials)
    ratios = [x / y for x, y in zip(t1, tb)]
    print(f"{a.rovers} rovers, {a.reward}: per trial-generation, 1 trial {statistics.median(t1) * 1e3:.3f} ms, "
          f"{a.trials} trials {statistics.median(tb) * 1e3:.3f} ms; batched speedup {sum(t1) / sum(tb):.3f}x "
          f"(total), {statistics.median(ratios):.3f}x (median of {a.rounds} rounds)")


if __name__ == "__main__":
    main()
