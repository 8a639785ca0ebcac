"""What a step of the learned difference costs against D's, as ratios measured in one run.

Whole Experiment runs (no MLflow, one thread, after a short warm-up run of each
setting) of ``reward=difference`` on its default engine (the fused kernel where it
runs), D on the eager engine, and ``reward=learned_difference`` without its warm-up
(eager: its model is torch or numpy code), at each size; prints milliseconds per generation (rover) or per
1000 steps (bar) and the ratios to D's.

    python benchmarks/learned_difference_cost.py                  # ~4 minutes
    python benchmarks/learned_difference_cost.py --rovers 10 --trials 1,10
"""
from __future__ import annotations

import argparse
import time

SETTINGS = {  # (overrides, units of work per run, the unit's name)
    "bar": (["domain=bar", "learner.steps=20000"], 20, "1000 steps"),
    "rover10": (["experiment=rover10_paper", "learner.generations=20"], 20, "generation"),
    "rover100": (["experiment=rover100_paper", "learner.generations=2"], 2, "generation"),
}
CELLS = (("D", ["reward=difference"]), ("D eager", ["reward=difference", "learner.engine=eager"]),
         ("learned", ["reward=learned_difference", "approximator.warmup=0"]))  # every step differenced
NEIGHBOURS = {"rover100": 2}  # also timed with approximator.neighbours=k (the 100-rover runs' k)


def timed(over: list[str]) -> tuple[float, str]:
    from difference_rewards import Experiment
    from difference_rewards.config import compose, to_config

    cfg = to_config(compose(over + ["tracking.enabled=false", "progress=off"]))
    start = time.perf_counter()
    result = Experiment(cfg, in_worker=True).run()  # in a worker: one thread, as a sweep's job
    return time.perf_counter() - start, result.engine.split(" ")[0]


def main(argv=None) -> None:
    import torch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="bar,rover10,rover100")
    ap.add_argument("--trials", default="1,10", help="trials batched in one job, comma-separated")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print("| setting | trials | D (engine) | D eager | learned | learned / D | learned / D eager |")
    print("|---|---|---|---|---|---|---|")
    for name in args.settings.split(","):
        over, units, unit = SETTINGS[name]
        for trials in (int(t) for t in args.trials.split(",")):
            if name == "rover100" and trials > 1:
                continue  # seconds a generation already at one trial
            row = {}
            for label, extra in cells(name):
                cell = over + extra + [f"trials={trials}"]
                warm = "learner.generations=1" if "rover" in name else "learner.steps=500"
                timed([warm if x == over[1] else x for x in cell])
                seconds, engine = timed(cell)
                row[label] = (1000 * seconds / units, engine)
            (d, d_engine), e = row.pop("D"), row.pop("D eager")[0]
            for label, (learned, _) in row.items():
                print(f"| {name}, ms per {unit} | {trials} | {d:.1f} ({d_engine}) | {e:.1f} | {label}: "
                      f"{learned:.1f} | {learned / d:.1f}x | {learned / e:.1f}x |", flush=True)


def cells(name: str) -> tuple:
    """CELLS, and the learned difference with the setting's neighbours, if it has them."""
    if name not in NEIGHBOURS:
        return CELLS
    k = NEIGHBOURS[name]
    return CELLS + ((f"learned, neighbours {k}", CELLS[-1][1] + [f"approximator.neighbours={k}"]),)

if __name__ == "__main__":
    main()
