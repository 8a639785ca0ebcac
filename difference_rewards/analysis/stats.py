"""The statistics the paper's figures need.

Every statistic says how many trials it rests on; an empty group gives NaN and a
count of 0, never a silent average.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..options import option

# an interval over fewer trials than this is not shown ("n too small"): a percentile
# bootstrap of 2 trials, say, has 4 distinct resamples and an interval that means nothing
MIN_INTERVAL_N = 10
TOO_FEW = "n too small"
# the paper's ratios of converged performance (reward names)
PAIRS = (("approx_difference", "difference"), ("difference", "global"), ("approx_difference", "global"))
REWARDS = ("global", "difference", "approx_difference")


def label(reward: str) -> str:
    """A reward's short name in tables and plots (its registered label: G, D, D_hat)."""
    try:
        return option("reward", reward).label
    except ValueError:  # a reward this installation does not know: its own name
        return reward


def tail_mean(values, tail: float = 0.1) -> float:
    """The converged value of a curve: the mean of its last ``tail`` share of points
    (at least one); NaN for an empty curve."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    return float(v[-max(1, int(round(v.size * tail))):].mean())


def mean_sem(curves: pd.DataFrame) -> pd.DataFrame:
    """Per reward and step: mean, standard error of the mean (sigma / sqrt(n)), n."""
    g = curves.groupby(["reward", "step"])["value"]
    out = g.agg(mean="mean", std=lambda v: v.std(ddof=1), n="count").reset_index()
    out["sem"] = out["std"] / np.sqrt(out["n"])
    return out.drop(columns="std")


def converged(curves: pd.DataFrame, tail: float = 0.1) -> pd.DataFrame:
    """Each trial's converged value: its mean over the last ``tail`` of its logged steps."""
    rows = [
        {"reward": r, "seed": s, "value": tail_mean(g.sort_values("step")["value"], tail)}
        for (r, s), g in curves.groupby(["reward", "seed"])
    ]
    return pd.DataFrame(rows, columns=["reward", "seed", "value"])


def bootstrap_ratio(num: np.ndarray, den: np.ndarray, n_boot: int = 10_000, seed: int = 0,
                    level: float = 0.95, min_n: int = MIN_INTERVAL_N) -> tuple[float, float, float]:
    """mean(num) / mean(den) with a percentile bootstrap CI, trials resampled per group.

    NaN (all three) when either group is empty; the interval NaN when either group has
    fewer than ``min_n`` trials (see :func:`interval_text`).
    """
    num, den = np.asarray(num, float), np.asarray(den, float)
    if num.size == 0 or den.size == 0:
        return float("nan"), float("nan"), float("nan")
    if min(num.size, den.size) < max(min_n, 2):
        return float(num.mean() / den.mean()), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    a = rng.choice(num, (n_boot, num.size)).mean(1)
    b = rng.choice(den, (n_boot, den.size)).mean(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = a / b
    lo, hi = np.nanpercentile(ratios, [50 * (1 - level), 50 * (1 + level)])
    return float(num.mean() / den.mean()), float(lo), float(hi)


def interval_text(lo: float, hi: float, n: int, digits: int = 3, min_n: int = MIN_INTERVAL_N) -> str:
    """``[lo, hi]``, or "n too small" where the interval rests on fewer than ``min_n`` trials."""
    if n < max(min_n, 2) or not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{TOO_FEW} (n = {n})" if n < max(min_n, 2) else "-"
    return f"[{lo:.{digits}g}, {hi:.{digits}g}]"


def learning_speed(mean_curve: pd.DataFrame, final: float, fraction: float = 0.9) -> float:
    """First step where a mean curve (columns step, mean) reaches ``fraction`` of ``final``.

    NaN when the curve is empty or never gets there.
    """
    if mean_curve.empty or not np.isfinite(final):
        return float("nan")
    c = mean_curve.sort_values("step")
    hit = c[c["mean"] >= fraction * final]
    return float(hit["step"].iloc[0]) if len(hit) else float("nan")


def summary(curves: pd.DataFrame, rewards=REWARDS, pairs=PAIRS, min_n: int = MIN_INTERVAL_N) -> dict:
    """Converged performance per reward, the ratios ``pairs`` (default: the paper's) with
    95% bootstrap CIs (from ``min_n`` trials a group), and the steps to 90% of the final value."""
    conv = converged(curves)
    stats = mean_sem(curves)
    per_reward = []
    for r in rewards:
        v = conv.loc[conv.reward == r, "value"].to_numpy()
        final = float(v.mean()) if v.size else float("nan")
        sem = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else float("nan")
        per_reward.append({
            "reward": label(r), "trials": int(v.size), "converged": final, "sem": sem,
            "steps_to_90pct": learning_speed(stats[stats.reward == r], final),
        })
    ratios = []
    for a, b in pairs:
        num = conv.loc[conv.reward == a, "value"].to_numpy()
        den = conv.loc[conv.reward == b, "value"].to_numpy()
        ratio, lo, hi = bootstrap_ratio(num, den, min_n=min_n)
        ratios.append({"ratio": f"{label(a)}/{label(b)}", "value": ratio, "ci_low": lo, "ci_high": hi,
                       "95% interval": interval_text(lo, hi, min(num.size, den.size), min_n=min_n),
                       "trials": f"{num.size}/{den.size}"})
    return {"per_reward": pd.DataFrame(per_reward), "ratios": pd.DataFrame(ratios)}
