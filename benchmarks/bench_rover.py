"""Rover throughput: agent-steps per second, and peak memory of a paper-scale job.

One rover acting for one step in one team, with its reward and (for D_hat) its
approximator update, is one agent-step. Each generation runs 2k = 50 teams x 25
steps x N rovers, plus the champion's evaluation episode on logged generations.
Runs whole Experiments (no MLflow) on one thread, for 10 and 100 rovers, each
reward, and a few trial batch sizes; then projects Figures 3 and 4 on 2 cores.

    python benchmarks/bench_rover.py                 # ~5 minutes
    python benchmarks/bench_rover.py --device cuda   # on a GPU, if present
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchlib import concurrent_total  # noqa: E402

# the pinned paper settings benchmarked, by rover count (sizes and generations from conf/)
EXPERIMENTS = {10: "rover10_paper", 100: "rover100_paper"}


def rewards() -> list[str]:
    from difference_rewards.config import options

    return list(options("reward"))


def build(n_rovers: int, reward: str, trials: int, generations: int | None, device: str):
    """The pinned paper setting for ``n_rovers`` (``generations``: None for the paper's)."""
    from difference_rewards.config import compose, to_config

    over = [f"experiment={EXPERIMENTS[n_rovers]}", f"reward={reward}", f"trials={trials}", f"device={device}",
            "tracking.enabled=false", "progress=off"]
    if generations is not None:
        over.append(f"learner.generations={generations}")
    return to_config(compose(over))


def rate(n_rovers: int, reward: str, trials: int, generations: int, device: str = "cpu") -> float:
    import torch

    from difference_rewards import Experiment

    torch.set_num_threads(1)
    cfg = build(n_rovers, reward, trials, generations, device)
    Experiment(build(n_rovers, reward, trials, 2, device)).run()  # warm up
    t0 = time.perf_counter()
    Experiment(cfg).run()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    dt = time.perf_counter() - t0
    d, k = cfg.domain, cfg.learner.population_size
    agent_steps = trials * generations * 2 * k * d.steps * n_rovers  # training episodes only
    return agent_steps / dt


def peak_memory_mb(n_rovers: int, trials: int, generations: int = 3) -> float:
    """Peak RSS (VmHWM) of a fresh process running a paper-size job for a few generations."""
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "from bench_rover import build\n"
        "from difference_rewards import Experiment\n"
        "Experiment(build(%d, 'approx_difference', %d, %d, 'cpu')).run()\n"
        "print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1])"
        % (os.path.dirname(os.path.abspath(__file__)), n_rovers, trials, generations)
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--generations", type=int, default=20)
    ap.add_argument("--batches", default="1,10")
    ap.add_argument("--rovers", default="10,100")
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    rovers = [int(r) for r in args.rovers.split(",")]
    print(f"# rover benchmark, device {args.device}, 1 thread, {args.generations} generations\n")
    print("| rovers | reward | trials batched | agent-steps/s |")
    print("|---|---|---|---|")
    best = {}
    for n in rovers:
        for reward in rewards():
            for t in batches:
                r = rate(n, reward, t, args.generations, args.device)
                best[(n, reward)] = max(best.get((n, reward), (0.0, 1)), (r, t))
                print(f"| {n} | {reward} | {t} | {r:,.0f} |", flush=True)
    print("\n| rovers | reward | trials batched | 2 processes together (agent-steps/s) |")
    print("|---|---|---|---|")
    both = {}
    for n in rovers:
        for reward in rewards():
            t = best[(n, reward)][1]
            both[(n, reward)] = concurrent_total(rate, (n, reward, t, 2, args.device), (n, reward, t, args.generations, args.device))
            print(f"| {n} | {reward} | {t} | {both[(n, reward)]:,.0f} |", flush=True)
    print()
    for n in rovers:
        paper = build(n, "global", 1, None, "cpu")
        gens, k, T = paper.learner.generations, paper.learner.population_size, paper.domain.steps
        per_reward = 150 * gens * 2 * k * T * n
        hours = sum(per_reward / both[(n, r)] for r in rewards()) / 3600
        fig = 3 if n == 10 else 4
        print(f"Projected Figure {fig} ({len(rewards())} rewards x 150 trials x {gens} generations, {n} rovers) "
              f"on 2 cores, from the 2-process rates: {hours:.1f} h")
    if args.device == "cpu":
        for n in rovers:
            for t in sorted({1, max(batches)}):
                print(f"Peak RSS, {n} rovers, D_hat, {t} trial(s) batched: {peak_memory_mb(n, t):.0f} MB")


if __name__ == "__main__":
    main()
