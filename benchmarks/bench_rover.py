"""Rover throughput: agent-steps per second, as ratios measured in one run.

One rover acting for one step in one team, with its reward and (for D_hat) its
approximator update, is one agent-step. Each generation runs 2k = 50 teams x 25
steps x N rovers, plus the champion's evaluation episode on logged generations.
Times whole Experiment runs (no MLflow; the job's config checks and digest are made
before the clock starts, as they are once per job) on one thread: the fused kernel and
the eager torch engine of this checkout, optionally the code of an earlier checkout
(``--previous``) and the public pure-Python rover code (``--peer``, a checkout of
github.com/AADILab/AADI-Rover-Domain, timed with G at the same sizes); then two
processes at once (this machine's 2 cores) to project Figures 3 and 4.

    python benchmarks/bench_rover.py                        # ~9 minutes (--repeats 3: ~25)
    python benchmarks/bench_rover.py --no-eager --repeats 3 --rovers 10   # fused only, median of 3 rounds
    git worktree add /tmp/prev <commit> && python benchmarks/bench_rover.py --previous /tmp/prev
    git clone https://github.com/AADILab/AADI-Rover-Domain /tmp/peer && python benchmarks/bench_rover.py --peer /tmp/peer
    python benchmarks/bench_rover.py --device cuda --rovers 100 --batches 10,50,150   # one GPU: Figure 4's time
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchlib import concurrent_total, figure, machine_clock  # noqa: E402

# the pinned paper settings benchmarked, by rover count (sizes and generations from conf/)
EXPERIMENTS = {10: "rover10_paper", 100: "rover100_paper"}
REWARDS, PAPER_TRIALS = figure("figure3")  # Figures 3 and 4: rewards, statistical runs per reward
assert (REWARDS, PAPER_TRIALS) == figure("figure4"), "the benchmark projects Figures 3 and 4 alike"
HERE = os.path.dirname(os.path.abspath(__file__))


def rewards() -> list[str]:
    return REWARDS


def overrides(n_rovers: int, reward: str, trials: int, generations: int | None, device: str,
              engine: str | None) -> list[str]:
    over = [f"experiment={EXPERIMENTS[n_rovers]}", f"reward={reward}", f"trials={trials}", f"device={device}",
            "tracking.enabled=false", "progress=off"]
    if engine is not None:
        over.append(f"learner.engine={engine}")
    if generations is not None:
        over.append(f"learner.generations={generations}")
    return over


def build(n_rovers: int, reward: str, trials: int, generations: int | None, device: str, engine: str | None = None):
    from difference_rewards.config import compose, to_config

    return to_config(compose(overrides(n_rovers, reward, trials, generations, device, engine)))


def agent_steps(cfg) -> int:
    d, k = cfg.domain, cfg.learner.population_size
    return cfg.trials * cfg.learner.generations * 2 * k * d.steps * d.n_rovers  # training episodes only


def rate(n_rovers: int, reward: str, trials: int, generations: int, device: str = "cpu",
         engine: str | None = "auto") -> float:
    """Agent-steps/s of a whole Experiment on one thread, after a 2-generation warm-up."""
    import torch

    from difference_rewards import Experiment

    torch.set_num_threads(1)
    Experiment(build(n_rovers, reward, trials, 2, device, engine)).run()  # warm-up: kernel build, caches
    cfg = build(n_rovers, reward, trials, generations, device, engine)
    job = Experiment(cfg)  # the config's validation and digest: once per job, not per generation
    t0 = time.perf_counter()
    job.run()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return agent_steps(cfg) / (time.perf_counter() - t0)


# the same measurement of an earlier checkout's code, in a process that imports it
PREVIOUS = """
import json, sys, time, torch
torch.set_num_threads(1)
from difference_rewards import Experiment
from difference_rewards.config import compose, to_config
over = json.loads(sys.argv[1])
Experiment(to_config(compose(over + ["learner.generations=2"]))).run()
cfg = to_config(compose(over))
job = Experiment(cfg)
t0 = time.perf_counter(); job.run(); dt = time.perf_counter() - t0
d, k = cfg.domain, cfg.learner.population_size
print(cfg.trials * cfg.learner.generations * 2 * k * d.steps * d.n_rovers / dt)
"""


def previous_rate(checkout: str, n_rovers: int, reward: str, trials: int, generations: int) -> float:
    over = overrides(n_rovers, reward, trials, generations, "cpu", None)
    env = {**os.environ, "PYTHONPATH": os.path.join(checkout, "deploy/ros2/dr_robot") + os.pathsep + checkout,
           "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", PREVIOUS, json.dumps(over)], capture_output=True, text=True,
                             env=env, cwd=tmp, check=True)
    return float(out.stdout.strip().splitlines()[-1])


# the peer's own G training loop (rover_domain_example.rover_global) at our sizes
PEER = """
import os, sys, time, types
sys.path.insert(0, sys.argv[1])
sys.modules["Visualizer.visualizer"] = types.SimpleNamespace(run_visualizer=lambda: None)  # pygame-free
import numpy as np
np.mat = np.asmatrix  # the peer predates NumPy 2, which removed np.mat
from parameters import parameters as p
n, gens = int(sys.argv[2]), int(sys.argv[3])
side = 25.0 if n <= 10 else 50.0
p.update(n_rovers=n, n_poi=n, x_dim=side, y_dim=side, steps=25, pop_size=50, n_hid=16, generations=gens,
         stat_runs=1, sample_rate=10**9, observation_radius=1.6, rover_config_type="Concentrated")
import create_world, rover_domain_example
create_world.create_world_setup(1)  # its placement loops need a small radius; then no radius, as ours
p["observation_radius"] = 1e9
t0 = time.perf_counter(); rover_domain_example.rover_global(); dt = time.perf_counter() - t0
print(gens * p["pop_size"] * p["steps"] * n / dt)
"""


def peer_rate(checkout: str, n_rovers: int, generations: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", PEER, os.path.abspath(checkout), str(n_rovers), str(generations)],
                             capture_output=True, text=True, cwd=tmp, check=True,
                             env={**os.environ, "OMP_NUM_THREADS": "1"})
    return float(out.stdout.strip().splitlines()[-1])


def hours(n_rovers: int, rates: dict[str, float]) -> float:
    """Paper-scale Figure 3 (10 rovers) or 4 (100): every reward x 150 trials, from ``rates``."""
    paper = build(n_rovers, "global", PAPER_TRIALS, None, "cpu")
    return sum(agent_steps(paper) / rates[r] for r in rewards()) / 3600


def per_batch(generations: int, trials: int) -> int:
    """Generations of a run of ``trials`` batched: the same trial-generations as ``generations`` of one trial."""
    return max(2, round(generations / trials))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--generations", type=int, default=300,
                    help="generations of a one-trial run at 10 rovers (a sixth at 100); a run of t trials batched "
                         "runs 1/t of them, so every cell times the same work")
    ap.add_argument("--batches", default="1,10")
    ap.add_argument("--rovers", default="10,100")
    ap.add_argument("--previous", help="a checkout of earlier code of this project, timed the same way")
    ap.add_argument("--peer", help="a checkout of AADILab/AADI-Rover-Domain, timed with G")
    ap.add_argument("--peer-generations", type=int, default=4)
    ap.add_argument("--no-eager", action="store_true", help="skip the eager torch reference (the slow part)")
    ap.add_argument("--repeats", type=int, default=1,
                    help="rounds over the batch sizes; each cell is the median of its rounds")
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    rovers = [int(r) for r in args.rovers.split(",")]
    gpu = args.device.startswith("cuda")
    engines = ["auto"] if gpu else ["fused"] + ([] if args.no_eager else ["eager"])
    print(f"# rover benchmark, device {args.device}, 1 thread, {args.generations} trial-generations per measurement "
          f"at 10 rovers ({max(2, args.generations // 6)} at 100), median of {args.repeats} round(s)\n")
    print(f"At the start, {machine_clock()}\n", flush=True)
    cols = engines + (["previous"] if args.previous else [])
    print("| rovers | reward | trials batched | " + " | ".join(f"{c} (agent-steps/s)" for c in cols)
          + ("" if gpu or args.no_eager else " | fused / eager") + (" | fused / previous" if args.previous else "") + " |")
    print("|---" * (3 + len(cols) + (0 if gpu or args.no_eager else 1) + bool(args.previous)) + "|")
    best = {}
    for n in rovers:
        gens = args.generations if n <= 10 else max(2, args.generations // 6)
        for reward in rewards():
            # each repeat measures every batch size and engine (the previous code too) in
            # turn, and each cell is the median of its repeats: the machine's speed drifts
            # between measurements by more than the gaps measured, not within a round
            def one_round(n=n, reward=reward, gens=gens):
                cells = {t: {e: rate(n, reward, t, per_batch(gens, t), args.device, e) for e in engines}
                         for t in batches}
                for t in batches if args.previous else ():
                    cells[t]["previous"] = previous_rate(args.previous, n, reward, t, per_batch(gens, t))
                return cells

            rounds = [one_round() for _ in range(args.repeats)]
            for t in batches:
                r = {c: statistics.median(rd[t][c] for rd in rounds) for c in cols}
                top = r[engines[0]]
                best[(n, reward)] = max(best.get((n, reward), (0.0, 1)), (top, t))
                cells = [f"{r[c]:,.0f}" for c in cols]
                if "eager" in r:
                    cells.append(f"{r['fused'] / r['eager']:.1f}x")
                if args.previous:
                    cells.append(f"{r['fused'] / r['previous']:.1f}x")
                print(f"| {n} | {reward} | {t} | " + " | ".join(cells) + " |", flush=True)
    if args.peer:
        print("\n| rovers | peer (AADI-Rover-Domain, G, agent-steps/s) | ours fused, G, 1 trial | ours / peer |")
        print("|---|---|---|---|")
        for n in rovers:
            peer = peer_rate(args.peer, n, args.peer_generations if n <= 10 else 1)
            ours = rate(n, "global", 1, args.generations if n <= 10 else max(2, args.generations // 6), args.device)
            print(f"| {n} | {peer:,.0f} | {ours:,.0f} | {ours / peer:.0f}x |", flush=True)
    print()
    if gpu:
        for n in rovers:
            rates = {rw: best[(n, rw)][0] for rw in rewards()}
            fig = 3 if n == 10 else 4
            print(f"Projected paper-scale Figure {fig} on this one GPU ({len(rewards())} rewards x {PAPER_TRIALS} "
                  f"trials, {n} rovers, best batch per reward, one job at a time): {hours(n, rates) * 60:.0f} min")
        return
    print("| rovers | reward | trials batched | 2 processes together, fused (agent-steps/s) |")
    print("|---|---|---|---|")
    both = {}
    for n in rovers:
        gens = args.generations if n <= 10 else max(2, args.generations // 6)
        for reward in rewards():
            t = best[(n, reward)][1]
            both[(n, reward)] = concurrent_total(rate, (n, reward, t, 2, args.device),
                                                 (n, reward, t, per_batch(gens, t), args.device))
            print(f"| {n} | {reward} | {t} | {both[(n, reward)]:,.0f} |", flush=True)
    print(f"\nAt the end, {machine_clock()}\n")
    for n in rovers:
        fig = 3 if n == 10 else 4
        h = hours(n, {rw: both[(n, rw)] for rw in rewards()})
        print(f"Projected paper-scale Figure {fig} ({len(rewards())} rewards x {PAPER_TRIALS} trials, {n} rovers) "
              f"on the 2 cores, from the 2-process rates: {h:.2f} h ({h * 60:.0f} min)")


if __name__ == "__main__":
    main()
