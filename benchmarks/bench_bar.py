"""Bar-problem throughput: agent-steps per second at the paper's sizes.

One agent choosing a night, being rewarded and updating its table is one
agent-step. Runs whole Experiments (logging every 1000 steps, as a job does, no
MLflow), on the fused kernel and on the numpy reference (the eager engine),
first one process at a time for each reward and trial batch size, then two
processes at once (this machine's 2 cores) to project the full Figure 2 experiment
(3 rewards x 100 trials x 500,000 steps x 1000 agents).

    python benchmarks/bench_bar.py            # ~3 minutes
    python benchmarks/bench_bar.py --steps 2000 --batches 1,25
    git worktree add /tmp/prev <commit> && python benchmarks/bench_bar.py --previous /tmp/prev

``--previous`` times an earlier checkout of this project the same way, in its own
process (its kernel builds into the same cache under its own source hash).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from benchlib import concurrent_total, figure  # noqa: E402

REWARDS, PAPER_TRIALS = figure("figure2")  # Figure 2's rewards and runs per reward


def figure2_agent_steps_per_reward() -> int:
    from difference_rewards.config import compose, to_config

    paper = to_config(compose(["experiment=bar_paper"]))
    return PAPER_TRIALS * paper.learner.steps * paper.domain.n_agents


def rewards() -> list[str]:
    return REWARDS


def rate(reward: str, trials: int, steps: int, engine: str = "auto") -> float:
    from difference_rewards import Experiment
    from difference_rewards.config import compose

    # the pinned Figure 2 setting, `steps` long, no tracking
    cfg = compose(["experiment=bar_paper", f"reward={reward}", f"trials={trials}", f"learner.steps={steps}",
                   "tracking.enabled=false", "progress=off", f"learner.engine={engine}"])
    exp = Experiment(cfg)
    t0 = time.perf_counter()
    exp.run()
    return trials * exp.cfg.domain.n_agents * steps / (time.perf_counter() - t0)


# the same measurement, run by an earlier checkout's own code
PREVIOUS = """
import json, sys, time
from difference_rewards import Experiment
from difference_rewards.config import compose
reward, trials, steps = json.loads(sys.argv[1])
def once(n):
    cfg = compose(["experiment=bar_paper", f"reward={reward}", f"trials={trials}", f"learner.steps={n}",
                   "tracking.enabled=false", "progress=off"])
    exp = Experiment(cfg)
    t0 = time.perf_counter(); exp.run()
    return trials * exp.cfg.domain.n_agents * n / (time.perf_counter() - t0)
once(200)  # warm up: the kernel's build
print(once(steps))
"""


def previous_rate(checkout: str, reward: str, trials: int, steps: int) -> float:
    env = {**os.environ, "PYTHONPATH": os.path.join(checkout, "deploy/ros2/dr_robot") + os.pathsep + checkout,
           "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", PREVIOUS, json.dumps([reward, trials, steps])],
                             capture_output=True, text=True, env=env, cwd=tmp, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--batches", default="1,10,25,50")
    ap.add_argument("--previous", help="a checkout of earlier code of this project, timed the same way")
    ap.add_argument("--no-eager", action="store_true", help="skip the numpy reference (the slow part)")
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    print(f"# bar benchmark: 1000 agents, 10 nights, {args.steps} steps, {platform.processor() or platform.machine()}, {os.cpu_count()} cores\n")
    cols = ([] if args.no_eager else ["eager (numpy)"]) + (["previous code"] if args.previous else [])
    print("| reward | trials batched | fused, 1 process (M agent-steps/s) | "
          + "".join(f"{c} | fused / {c.split()[0]} | " for c in cols))
    print("|---" * (3 + 2 * len(cols)) + "|")
    best = {}
    rate("global", 1, 200)  # warm up: the kernel's build
    for reward in rewards():
        for t in batches:
            r = rate(reward, t, args.steps)
            others = ([] if args.no_eager else [rate(reward, t, args.steps, "eager")])
            if args.previous:
                others.append(previous_rate(args.previous, reward, t, args.steps))
            best[reward] = max(best.get(reward, (0, 0)), (r, t))
            print(f"| {reward} | {t} | {r / 1e6:.1f} | " + "".join(f"{o / 1e6:.1f} | {r / o:.2f}x | " for o in others),
                  flush=True)
    print("\n| reward | trials batched | 2 processes together, fused (M agent-steps/s) | Figure 2 share (min) |")
    print("|---|---|---|---|")
    total_s = 0.0
    for reward in rewards():
        t = best[reward][1]
        r2 = concurrent_total(rate, (reward, t, 200), (reward, t, args.steps))
        share = figure2_agent_steps_per_reward() / r2
        total_s += share
        print(f"| {reward} | {t} | {r2 / 1e6:.1f} | {share / 60:.1f} |", flush=True)
    print(f"\nProjected Figure 2 (3 x 100 trials x 500,000 steps x 1000 agents) on 2 cores: {total_s / 60:.1f} min")


if __name__ == "__main__":
    main()
