"""The small search that chose the learned difference's model defaults.

Short runs on search seeds (1000 and up: never the seeds the results are reported
on), over a grid of the model's size and learning rate (the bar) or its pooling and
learning rate (the rover), or the POIs' neighbours pooled (100 rovers), beside G and D on the same seeds and budget. Each cell is one job of
``trials`` batched trials; two jobs run at once (one per core). Prints a Markdown
table: the final G (mean over trials), the model's held-out R^2, the sign agreement
of its differences with D's, and the job's seconds.

    python analysis/learned_difference_search.py --domain bar
    python analysis/learned_difference_search.py --domain rover --generations 150
    python analysis/learned_difference_search.py --domain rover100 --generations 100 --trials 1
"""
from __future__ import annotations

import argparse
import itertools
import multiprocessing as mp
import time

import numpy as np

GRIDS = {
    "bar": {"approximator.hidden": [16, 32], "approximator.lr": [0.001, 0.003, 0.01]},
    "rover": {"approximator.pooling": ["sum", "log_sum"], "approximator.lr": [0.003, 0.01, 0.03]},
    "rover100": {"approximator.neighbours": [2, 4, 8]},  # all 100 cost 15 s a generation
}
BASES = {"bar": ["domain=bar", "scale=quick"], "rover": ["domain=rover", "scale=quick"],
         "rover100": ["experiment=rover100_paper"]}


def run(over: list[str]) -> dict:
    import torch

    from difference_rewards import Experiment
    from difference_rewards.config import compose, to_config

    torch.set_num_threads(1)
    start = time.monotonic()
    result = Experiment(to_config(compose(over + ["tracking.enabled=false", "progress=off"])), in_worker=True).run()
    out = {"seconds": time.monotonic() - start, "engine": result.engine}
    for k in ("G", "model_r2", "D_hat_sign_agreement", "D_hat_error"):
        if k in result.curve:
            out[k] = float(np.mean(result.final(k)))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", choices=sorted(GRIDS), required=True)
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--generations", type=int, default=150, help="rover: generations per job")
    ap.add_argument("--steps", type=int, default=None, help="bar: learner steps per job (default: the quick scale's)")
    args = ap.parse_args(argv)
    base = BASES[args.domain] + [f"trials={args.trials}", f"seed={args.seed}"]
    if args.domain != "bar":
        base.append(f"learner.generations={args.generations}")
    elif args.steps:
        base.append(f"learner.steps={args.steps}")
    grid = GRIDS[args.domain]
    cells = [("G", base + ["reward=global"]), ("D", base + ["reward=difference"])]
    for values in itertools.product(*grid.values()):
        label = ", ".join(f"{k.split('.')[-1]} {v}" for k, v in zip(grid, values))
        cells.append((label, base + ["reward=learned_difference"] + [f"{k}={v}" for k, v in zip(grid, values)]))
    with mp.get_context("spawn").Pool(2) as pool:
        results = pool.map(run, [over for _, over in cells])
    print(f"{args.domain}: {' '.join(base)}\n")
    print("| reward / model | final G | model R^2 | sign agreement with D | seconds |")
    print("|---|---|---|---|---|")
    fmt = lambda r, k: f"{r[k]:.4g}" if k in r else "-"  # noqa: E731
    for (label, _), r in zip(cells, results):
        print(f"| {label} | {fmt(r, 'G')} | {fmt(r, 'model_r2')} | {fmt(r, 'D_hat_sign_agreement')} | "
              f"{r['seconds']:.1f} |")


if __name__ == "__main__":
    main()
