"""The figure a sweep's parent run carries: the learning curve of each reward over its
jobs' trials (mean +- 1 SEM), so the run's page in the MLflow UI shows the result."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..options import math_label, option, options


def trial_curves(c, run_id: str) -> list[dict[int, float]]:
    """Each trial's G by step of one job's run (``G/seed_<s>``; one trial: ``G``)."""
    keys = [k for k in c.get_run(run_id).data.metrics if k.startswith("G/seed_")] or ["G"]
    return [{m.step: m.value for m in c.get_metric_history(run_id, k)} for k in keys]


def learning_curves(c, jobs: list[dict], path: Path, title: str) -> Path | None:
    """Plot G against step, one line per reward over every trial of its jobs that
    ended well (``jobs``: the sweep's records, with each job's ``run_id``); None when
    no job has a run. The trials of a reward share their steps (a sweep's jobs)."""
    by_reward: dict[str, list[dict[int, float]]] = {}
    for job in jobs:
        if job.get("status") in ("COMPLETED", "SKIPPED") and job.get("run_id"):
            by_reward.setdefault(job.get("reward") or "-", []).extend(trial_curves(c, job["run_id"]))
    if not by_reward:
        return None
    import matplotlib  # matplotlib: 0.6 s, for the end of a sweep only (dr-train imports this module)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # as above

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    order = list(options("reward"))  # G, D, D_hat, ...: the registry's order
    for reward, curves in sorted(by_reward.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)):
        steps = sorted(set.intersection(*(set(cv) for cv in curves)))
        if not steps:
            continue
        values = np.array([[cv[s] for s in steps] for cv in curves])
        mean = values.mean(axis=0)
        sem = values.std(axis=0, ddof=1) / np.sqrt(len(values)) if len(values) > 1 else np.zeros_like(mean)
        try:
            name = math_label(option("reward", reward).label)
        except ValueError:  # a reward this installation does not know: its own name
            name = reward
        (line,) = ax.plot(steps, mean, label=f"{name} (n = {len(values)})")
        ax.fill_between(steps, mean - sem, mean + sem, color=line.get_color(), alpha=0.25, linewidth=0)
    ax.set_xlabel("step (generation for the rovers)")
    ax.set_ylabel("$G$ (system performance)")
    ax.set_title(f"{title}: mean $\\pm$ 1 SEM over trials")
    ax.legend(frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
