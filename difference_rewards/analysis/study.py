"""The factoredness-performance study: per-trial table, group points, correlations.

A trial row holds its size (rovers), approximator capacity (hidden units; none for
D), reward, converged G and the factoredness / learnability measured on its trained
run. A point is one (size, capacity): D_hat/D (D_hat trials over the D trials of
that size) against the mean factoredness of the D_hat trials, each with a 95%
bootstrap interval. Correlations across points resample trials within each group.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .runs import trial_histories
from .stats import MIN_INTERVAL_N, bootstrap_ratio, tail_mean

PARAMS = {"size": "domain.n_rovers", "hidden": "approximator.hidden", "approximator": "approximator.name"}
# trial columns from run metrics: uniform states (Sec. 5.4) and the trained team's own
MEASURES = ("factoredness", "learnability", "factoredness_ties", "visited_factoredness", "visited_factoredness_ties")
POINT_COLUMNS = ["size", "hidden", "trials", "D_trials", "ratio", "ratio_lo", "ratio_hi", "factoredness",
                 "fac_lo", "fac_hi", "learnability", "G_D_hat", "G_D"]


def trials(tracking_uri: str, experiment: str, tail: float = 0.1) -> pd.DataFrame:
    """One row per trial: size, hidden, reward, seed, G (tail mean) and the measures."""
    rows = []
    for run, seed, hist in trial_histories(tracking_uri, experiment, "G"):
        if not hist:
            continue
        p, m = run.data.params, run.data.metrics
        several = len(run.data.tags["seeds"].split(",")) > 1
        row = {"size": int(p[PARAMS["size"]]), "reward": run.data.tags["reward"], "seed": seed,
               "hidden": int(p[PARAMS["hidden"]]) if p.get(PARAMS["approximator"]) == "mlp" else np.nan,
               "G": tail_mean([x.value for x in hist], tail)}
        for name in MEASURES:
            key = name.replace("visited_", "visited/")
            row[name] = m.get(f"{key}/seed_{seed}" if several else key, np.nan)
        rows.append(row)
    df = pd.DataFrame(rows, columns=["size", "hidden", "reward", "seed", "G", *MEASURES])
    return df.drop_duplicates(["size", "hidden", "reward", "seed"], keep="first").sort_values(["size", "hidden", "seed"])


def _mean_ci(x: np.ndarray, n_boot: int, rng) -> tuple[float, float, float]:
    x = np.asarray(x, float)
    if x.size == 0:
        return (np.nan,) * 3
    if x.size < MIN_INTERVAL_N:  # as bootstrap_ratio: no interval on too few trials
        return float(x.mean()), np.nan, np.nan
    boots = rng.choice(x, (n_boot, x.size)).mean(1)
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def points(df: pd.DataFrame, n_boot: int = 10_000, seed: int = 0, fac: str = "factoredness") -> pd.DataFrame:
    """Per (size, hidden): D_hat/D and factoredness (column ``fac`` of the trials)
    with 95% bootstrap intervals."""
    rng = np.random.default_rng(seed)
    d = df[df.reward == "difference"]
    rows = []
    for (size, hidden), g in df[df.reward == "approx_difference"].groupby(["size", "hidden"]):
        den = d[d["size"] == size]["G"].to_numpy()
        ratio, lo, hi = bootstrap_ratio(g["G"].to_numpy(), den, n_boot, seed)
        f, flo, fhi = _mean_ci(g[fac].dropna().to_numpy(), n_boot, rng)
        rows.append({"size": size, "hidden": int(hidden), "trials": len(g), "D_trials": len(den),
                     "ratio": ratio, "ratio_lo": lo, "ratio_hi": hi,
                     "factoredness": f, "fac_lo": flo, "fac_hi": fhi,
                     "learnability": float(g["learnability"].mean()), "G_D_hat": float(g["G"].mean()),
                     "G_D": float(den.mean()) if den.size else np.nan})
    return pd.DataFrame(rows, columns=POINT_COLUMNS)


def _pearson(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 3 or np.std(x) == 0 or np.std(y) == 0:
        return np.nan
    return float(np.corrcoef(x, y)[0, 1])


def _rank(x) -> np.ndarray:
    """Average ranks from 1, NaN left NaN (pandas' ``rank()``, without its overhead)."""
    x = np.asarray(x, float)
    nan = np.isnan(x)
    _, inv, counts = np.unique(np.where(nan, np.inf, x), return_inverse=True, return_counts=True)
    ranks = (np.cumsum(counts) - (counts - 1) / 2.0)[inv.reshape(-1)]
    ranks[nan] = np.nan
    return ranks


def _spearman(x, y) -> float:
    return _pearson(_rank(x), _rank(y))


def correlations(df: pd.DataFrame, n_boot: int = 2_000, seed: int = 0, fac: str = "factoredness") -> pd.DataFrame:
    """Pearson and Spearman r between factoredness (column ``fac``) and D_hat/D
    across the points, with 95% intervals from resampling the trials of every group
    (D_hat and D)."""
    rng = np.random.default_rng(seed)
    base = points(df, n_boot=200, seed=seed, fac=fac)
    d = {s: g["G"].to_numpy() for s, g in df[df.reward == "difference"].groupby("size")}
    groups = [(size, g[fac].to_numpy(), g["G"].to_numpy(), d.get(size, np.array([])))
              for (size, _h), g in df[df.reward == "approx_difference"].groupby(["size", "hidden"])]
    boots = {"pearson": [], "spearman": []}
    for _ in range(n_boot):
        xs, ratio = [], []
        for size, f, G, den in groups:
            idx = rng.integers(len(G), size=len(G))
            if den.size == 0:
                continue
            xs.append(f[idx].mean())
            ratio.append(G[idx].mean() / rng.choice(den, den.size).mean())
        boots["pearson"].append(_pearson(xs, ratio))
        boots["spearman"].append(_spearman(xs, ratio))
    rows = []
    for name, fn in (("pearson", _pearson), ("spearman", _spearman)):
        lo, hi = np.nanpercentile(boots[name], [2.5, 97.5]) if np.isfinite(boots[name]).any() else (np.nan, np.nan)
        rows.append({"factoredness": fac, "correlation": name, "r": fn(base["factoredness"], base["ratio"]),
                     "lo": float(lo), "hi": float(hi), "points": len(base)})
    return pd.DataFrame(rows)
