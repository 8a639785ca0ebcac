"""Reading sweeps back from MLflow: per-trial histories and tidy curves.

Curves are tidy frames with columns ``reward, seed, step, value`` (one row per trial
and logged step).
"""
from __future__ import annotations

import pandas as pd

from ..tracking.mlflow_store import client as store_client
from .stats import tail_mean


def trial_histories(tracking_uri: str, experiment: str, metric: str = "G"):
    """Yield (run, seed, history sorted by step) for every trial of every FINISHED job run.

    A job with several batched trials logs ``metric/seed_<s>`` per trial; a job of
    one trial logs ``metric`` itself.
    """
    client = store_client(tracking_uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return
    for run in client.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'"):
        tags = run.data.tags
        if tags.get("kind") == "sweep" or "seeds" not in tags:
            continue
        seeds = [int(s) for s in tags["seeds"].split(",")]
        for seed in seeds:
            key = metric if len(seeds) == 1 else f"{metric}/seed_{seed}"
            yield run, seed, sorted(client.get_metric_history(run.info.run_id, key), key=lambda m: m.step)


def load_curves(tracking_uri: str, experiment: str, metric: str = "G", params: tuple[str, ...] = ()) -> pd.DataFrame:
    """Per-trial curves of ``metric`` from every FINISHED job run of an experiment;
    ``params``: run parameters (e.g. ``domain.coupling``) as more columns, which then
    tell runs apart as the reward does (None where a run has no such parameter)."""
    params = tuple(params)
    rows = [
        {**{p: run.data.params.get(p) for p in params},
         "reward": run.data.tags["reward"], "seed": seed, "step": m.step, "value": m.value}
        for run, seed, hist in trial_histories(tracking_uri, experiment, metric)
        for m in hist
    ]
    df = pd.DataFrame(rows, columns=[*params, "reward", "seed", "step", "value"])
    # a trial recorded twice (a forced rerun) counts once: keep its latest values
    key = [*params, "reward", "seed", "step"]
    return df.drop_duplicates(key, keep="last").sort_values(key)


def converged_by(tracking_uri: str, experiment: str, params: list[str], metric: str = "G",
                 tail: float = 0.1) -> pd.DataFrame:
    """Converged ``metric`` per trial of every FINISHED run, with the run's ``params``
    as columns: for comparing readings (options) side by side."""
    rows = []
    for run, seed, hist in trial_histories(tracking_uri, experiment, metric):
        row = {p: run.data.params.get(p) for p in params}
        row.update(reward=run.data.tags["reward"], seed=seed, value=tail_mean([m.value for m in hist], tail))
        rows.append(row)
    return pd.DataFrame(rows)
