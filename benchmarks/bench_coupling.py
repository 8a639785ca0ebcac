"""What tight coupling costs: ms per generation at coupling 3 against coupling 1, measured in one run.

Whole Experiment runs (no MLflow, one thread, after a one-generation warm-up of each
cell, the best of ``--repeats`` runs) of ``experiment=rover10_coupled`` (10 rovers, 10 POIs, radius 4) with 10 batched
trials, for G, D and D++: at coupling 1 on the default engine (the fused kernel, where
the reward has one) and on the eager one, and at coupling 3 (eager: the kernel's POIs
are loosely coupled). Prints a markdown table with the ratios of coupling 3 to each.

    python benchmarks/bench_coupling.py                 # about a minute
    python benchmarks/bench_coupling.py --generations 10 --trials 1
"""
from __future__ import annotations

import argparse
import time

import torch

from difference_rewards import Experiment
from difference_rewards.config import compose, to_config

REWARDS = ("global", "difference", "dpp")


def timed(over: list[str], generations: int, repeats: int) -> tuple[float, str]:
    """Seconds a generation of the run ``over`` (the best of ``repeats``), and its engine."""
    base = over + ["tracking.enabled=false", "progress=off", "log_every=1000"]
    Experiment(to_config(compose(base + ["learner.generations=1"])), in_worker=True).run()  # warm-up
    cfg = to_config(compose(base + [f"learner.generations={generations}"]))
    best = float("inf")
    for _ in range(repeats):  # the best: other work on the machine only ever adds time
        start = time.perf_counter()
        result = Experiment(cfg, in_worker=True).run()
        best = min(best, (time.perf_counter() - start) / generations)
    return best, result.engine.split(" ")[0]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=30)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    setting = ["experiment=rover10_coupled", f"trials={args.trials}"]
    print(f"ms per generation, 10 rovers, {args.trials} trials batched, {args.generations} generations a cell, "
          f"best of {args.repeats}")
    print("| reward | coupling 1 (engine) | coupling 1, eager | coupling 3 (engine) | 3 / 1 | 3 / 1 eager |")
    print("|---|---|---|---|---|---|")
    for reward in REWARDS:
        cell = setting + [f"reward={reward}"]
        one, e1 = timed(cell + ["domain.coupling=1"], args.generations, args.repeats)
        eager, _ = timed(cell + ["domain.coupling=1", "learner.engine=eager"], args.generations, args.repeats)
        three, e3 = timed(cell + ["domain.coupling=3"], args.generations, args.repeats)
        print(f"| {reward} | {1000 * one:.1f} ({e1}) | {1000 * eager:.1f} | {1000 * three:.1f} ({e3}) | "
              f"{three / one:.1f}x | {three / eager:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
