"""Factoredness sampling speed: seconds for 1,000,000 samples on one CPU thread.

Each sample draws a state, one agent's move and the other agents' moves, and
evaluates G, D, D_hat, the approximation and two controls (``difference_rewards.
measures``). Settings: the bar (1000 agents, 10 nights), 10 rovers / 10 POIs /
25x25 and 100 rovers / 100 POIs / 50x50, with trained-size approximators.

    python benchmarks/bench_factoredness.py               # ~2 minutes
    python benchmarks/bench_factoredness.py --samples 200000
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--samples", type=int, default=1_000_000)
    args = p.parse_args()
    torch.set_num_threads(1)
    from difference_rewards.config import compose, to_config
    from difference_rewards.domains.bar import BarDomain
    from difference_rewards.domains.rover import RoverDomain
    from difference_rewards.measures.rover import Approximation, measure_rover
    from difference_rewards.measures.bar import measure_bar

    n = args.samples
    rows = []
    bar = to_config(compose(["experiment=bar_paper"]))  # the pinned paper settings, from conf/
    d = bar.domain
    table = np.random.default_rng(0).random((1, d.n_agents, d.n_nights), dtype=np.float32)
    t = time.perf_counter()
    m = measure_bar(BarDomain.from_config(d), n, [0], table).result("delta")
    rows.append((f"bar, {d.n_agents} agents", time.perf_counter() - t, m))
    for experiment in ("rover10_paper", "rover100_paper"):
        cfg = to_config(compose([f"experiment={experiment}", "reward=approx_difference"]))
        N, a = cfg.domain.n_rovers, cfg.approximator
        dom = RoverDomain(cfg.domain)
        n_in = dom.obs_dim + dom.act_dim
        params = torch.randn(1, N, cfg.learner.population_size, n_in * a.hidden + 2 * a.hidden + 1) * 0.1
        t = time.perf_counter()
        m = measure_rover(dom, n, [0], Approximation(params, a.hidden, a.counterfactual_state)).result("delta")
        rows.append((f"rover, {N} rovers", time.perf_counter() - t, m))
    print(f"{'setting':<18} {'samples':>9} {'seconds':>8} {'samples/s':>11}  (one thread)")
    for name, dt, m in rows:
        print(f"{name:<18} {m.samples:>9} {dt:8.1f} {m.samples / dt:11.0f}")


if __name__ == "__main__":
    main()
