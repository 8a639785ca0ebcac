"""Where a fused rover generation's time goes: the whole run, the generation step, and
its one C call (``dr_ccea_generation``), per generation and per trial, on one thread.

    python benchmarks/split_rover_generation.py --rovers 10 --reward approx_difference --trials 1
    python benchmarks/split_rover_generation.py --rovers 10 --trials 10   # batched: per-trial cost

Run it a few times, alternating the settings compared: this shared machine's speed
moves by 10-30% between runs, so compare minima of alternating rounds.
"""
from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


class _TimedOps:
    """The kernel library with its ``dr_ccea_generation`` calls timed into ``acc``."""

    def __init__(self, inner, acc: dict):
        self._inner, self._acc = inner, acc

    def __getattr__(self, name):
        fn = getattr(self._inner, name)
        if name != "dr_ccea_generation":
            return fn

        def timed(*args):
            t0 = time.perf_counter()
            rc = fn(*args)
            self._acc["c"] += time.perf_counter() - t0
            return rc

        return timed


def main() -> None:
    from bench_rover import build
    from benchlib import rover_setting_args
    from difference_rewards import Experiment
    from difference_rewards.fused.rover import FusedRover

    a = rover_setting_args(__doc__, 1, generations=(int, 30))
    acc = {"step": 0.0, "c": 0.0, "n": 0}
    step = FusedRover.generation_step

    def timed_step(self, measure):
        if not isinstance(self.ops, _TimedOps):
            self.ops = _TimedOps(self.ops, acc)
        t0 = time.perf_counter()
        out = step(self, measure)
        acc["step"] += time.perf_counter() - t0
        acc["n"] += 1
        return out

    FusedRover.generation_step = timed_step
    Experiment(build(a.rovers, a.reward, a.trials, 2, "cpu")).run()  # warm-up: kernel build, caches
    acc.update(step=0.0, c=0.0, n=0)
    job = Experiment(build(a.rovers, a.reward, a.trials, a.generations, "cpu"))
    t0 = time.perf_counter()
    result = job.run()
    run = time.perf_counter() - t0
    if result.engine != "fused" or not acc["n"]:
        raise SystemExit(f"the fused engine did not run ({result.engine})")
    per = {k: acc[k] / acc["n"] * 1e3 for k in ("step", "c")}
    whole = run / a.generations * 1e3
    print(f"{a.rovers} rovers, {a.reward}, {a.trials} trial(s): a generation {whole:.2f} ms "
          f"(generation step {per['step']:.2f} ms, its C call {per['c']:.2f} ms, Python around it "
          f"{per['step'] - per['c']:.2f} ms); per trial {whole / a.trials:.3f} ms, C {per['c'] / a.trials:.3f} ms")


if __name__ == "__main__":
    main()
