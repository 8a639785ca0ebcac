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
    from difference_rewards.domains.bar import BarDomain
    from difference_rewards.domains.configs import RoverConfig
    from difference_rewards.domains.rover import RoverDomain
    from difference_rewards.measures.bar import measure_bar
    from difference_rewards.measures.rover import Approximation, measure_rover

    n = args.samples
    rows = []
    table = np.random.default_rng(0).random((1, 1000, 10), dtype=np.float32)
    t = time.perf_counter()
    m = measure_bar(BarDomain(1000, 10, 10.0), n, [0], table).result("delta")
    rows.append(("bar, 1000 agents", time.perf_counter() - t, m))
    for N, W in ((10, 25.0), (100, 50.0)):
        dom = RoverDomain(RoverConfig(n_rovers=N, n_pois=N, world_size=W))
        params = torch.randn(1, N, 25, 10 * 16 + 16 + 16 + 1) * 0.1
        t = time.perf_counter()
        m = measure_rover(dom, n, [0], Approximation(params, 16, "zero")).result("delta")
        rows.append((f"rover, {N} rovers", time.perf_counter() - t, m))
    print(f"{'setting':<18} {'samples':>9} {'seconds':>8} {'samples/s':>11}  (one thread)")
    for name, dt, m in rows:
        print(f"{name:<18} {m.samples:>9} {dt:8.1f} {m.samples / dt:11.0f}")


if __name__ == "__main__":
    main()
