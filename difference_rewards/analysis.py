"""Reading sweeps back from MLflow and the statistics the paper's figures need.

Curves are tidy frames with columns ``reward, seed, step, value`` (one row per trial
and logged step). Every statistic says how many trials it rests on; an empty group
gives NaN and a count of 0, never a silent average.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

PAIRS = (("approx_difference", "difference"), ("difference", "global"), ("approx_difference", "global"))
LABELS = {"global": "G", "difference": "D", "approx_difference": "D_hat"}


def trial_histories(tracking_uri: str, experiment: str, metric: str = "G"):
    """Yield (run, seed, history sorted by step) for every trial of every FINISHED job run.

    A job with several batched trials logs ``metric/seed_<s>`` per trial; a job of
    one trial logs ``metric`` itself.
    """
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri)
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


def load_curves(tracking_uri: str, experiment: str, metric: str = "G") -> pd.DataFrame:
    """Per-trial curves of ``metric`` from every FINISHED job run of an experiment."""
    rows = [
        {"reward": run.data.tags["reward"], "seed": seed, "step": m.step, "value": m.value}
        for run, seed, hist in trial_histories(tracking_uri, experiment, metric)
        for m in hist
    ]
    df = pd.DataFrame(rows, columns=["reward", "seed", "step", "value"])
    # a trial recorded twice (a forced rerun) counts once: keep its latest values
    return df.drop_duplicates(["reward", "seed", "step"], keep="last").sort_values(["reward", "seed", "step"])


def mean_sem(curves: pd.DataFrame) -> pd.DataFrame:
    """Per reward and step: mean, standard error of the mean (sigma / sqrt(n)), n."""
    g = curves.groupby(["reward", "step"])["value"]
    out = g.agg(mean="mean", std=lambda v: v.std(ddof=1), n="count").reset_index()
    out["sem"] = out["std"] / np.sqrt(out["n"])
    return out.drop(columns="std")


def converged(curves: pd.DataFrame, tail: float = 0.1) -> pd.DataFrame:
    """Each trial's converged value: its mean over the last ``tail`` of its logged steps."""
    def last(group: pd.DataFrame) -> float:
        k = max(1, int(round(len(group) * tail)))
        return group.sort_values("step")["value"].iloc[-k:].mean()

    rows = [
        {"reward": r, "seed": s, "value": last(g)} for (r, s), g in curves.groupby(["reward", "seed"])
    ]
    return pd.DataFrame(rows, columns=["reward", "seed", "value"])


def bootstrap_ratio(num: np.ndarray, den: np.ndarray, n_boot: int = 10_000, seed: int = 0,
                    level: float = 0.95) -> tuple[float, float, float]:
    """mean(num) / mean(den) with a percentile bootstrap CI, trials resampled per group.

    NaN (all three) when either group is empty.
    """
    num, den = np.asarray(num, float), np.asarray(den, float)
    if num.size == 0 or den.size == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    a = rng.choice(num, (n_boot, num.size)).mean(1)
    b = rng.choice(den, (n_boot, den.size)).mean(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = a / b
    lo, hi = np.nanpercentile(ratios, [50 * (1 - level), 50 * (1 + level)])
    return float(num.mean() / den.mean()), float(lo), float(hi)


def learning_speed(mean_curve: pd.DataFrame, final: float, fraction: float = 0.9) -> float:
    """First step where a mean curve (columns step, mean) reaches ``fraction`` of ``final``.

    NaN when the curve is empty or never gets there.
    """
    if mean_curve.empty or not np.isfinite(final):
        return float("nan")
    c = mean_curve.sort_values("step")
    hit = c[c["mean"] >= fraction * final]
    return float(hit["step"].iloc[0]) if len(hit) else float("nan")


def summary(curves: pd.DataFrame, rewards=("global", "difference", "approx_difference")) -> dict:
    """Converged performance per reward, the paper's ratios with 95% bootstrap CIs, and
    the steps to 90% of the final value."""
    conv = converged(curves)
    stats = mean_sem(curves)
    per_reward = []
    for r in rewards:
        v = conv.loc[conv.reward == r, "value"].to_numpy()
        final = float(v.mean()) if v.size else float("nan")
        sem = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
        per_reward.append({
            "reward": LABELS.get(r, r), "trials": int(v.size), "converged": final, "sem": sem,
            "steps_to_90pct": learning_speed(stats[stats.reward == r], final),
        })
    ratios = []
    for a, b in PAIRS:
        num = conv.loc[conv.reward == a, "value"].to_numpy()
        den = conv.loc[conv.reward == b, "value"].to_numpy()
        ratio, lo, hi = bootstrap_ratio(num, den)
        ratios.append({"ratio": f"{LABELS[a]}/{LABELS[b]}", "value": ratio, "ci_low": lo, "ci_high": hi,
                       "trials": f"{num.size}/{den.size}"})
    return {"per_reward": pd.DataFrame(per_reward), "ratios": pd.DataFrame(ratios)}


def plot_curves(curves: pd.DataFrame, ax, xlabel: str, ylabel: str = "G (system performance)"):
    """Mean curve per reward with a +-1 SEM band; the legend gives each curve's trials."""
    import seaborn as sns

    stats = mean_sem(curves)
    palette = sns.color_palette("colorblind", 3)
    for color, r in zip(palette, ("global", "difference", "approx_difference")):
        s = stats[stats.reward == r].sort_values("step")
        if s.empty:
            continue
        n = int(curves.loc[curves.reward == r, "seed"].nunique())
        ax.plot(s["step"], s["mean"], color=color, label=f"{LABELS[r]} (n={n})")
        band = s["sem"].fillna(0)
        ax.fill_between(s["step"], s["mean"] - band, s["mean"] + band, color=color, alpha=0.25, linewidth=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(frameon=False)
    return ax


def markdown_table(df: pd.DataFrame, digits: int = 3) -> str:
    """A GitHub markdown table of a small frame (numbers to ``digits`` significant)."""
    def fmt(v):
        if isinstance(v, float):
            return "nan" if not np.isfinite(v) else f"{v:.{digits}g}"
        return str(v)

    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def converged_by(tracking_uri: str, experiment: str, params: list[str], metric: str = "G",
                 tail: float = 0.1) -> pd.DataFrame:
    """Converged ``metric`` per trial of every FINISHED run, with the run's ``params``
    as columns: for comparing readings (options) side by side."""
    rows = []
    for run, seed, hist in trial_histories(tracking_uri, experiment, metric):
        k = max(1, int(round(len(hist) * tail)))
        row = {p: run.data.params.get(p) for p in params}
        row.update(reward=run.data.tags["reward"], seed=seed, value=float(np.mean([m.value for m in hist[-k:]])))
        rows.append(row)
    return pd.DataFrame(rows)
