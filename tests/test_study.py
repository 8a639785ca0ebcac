"""Study statistics on hand-made trials (difference_rewards.study)."""
import numpy as np
import pandas as pd
import pytest

from difference_rewards.analysis import study


def _trials(fac_by_size, ratio_by_size, n=4):
    rows = []
    for size in fac_by_size:
        for s in range(n):
            rows.append({"size": size, "hidden": np.nan, "reward": "difference", "seed": s, "G": 100.0,
                         "factoredness": np.nan, "learnability": np.nan, "factoredness_ties": np.nan})
            rows.append({"size": size, "hidden": 8, "reward": "approx_difference", "seed": s,
                         "G": 100.0 * ratio_by_size[size] + (s - 1.5), "factoredness": fac_by_size[size] + 0.001 * s,
                         "learnability": 0.1, "factoredness_ties": 0.4})
    return pd.DataFrame(rows)


def test_points_give_ratio_and_factoredness_with_intervals():
    df = _trials({5: 0.9, 10: 0.8}, {5: 0.9, 10: 0.7})
    pts = study.points(df, n_boot=500)
    row = pts[pts["size"] == 10].iloc[0]
    assert row["ratio"] == np.mean(100 * 0.7 + np.arange(4) - 1.5) / 100
    assert np.isnan(row["ratio_lo"]) and np.isnan(row["fac_hi"])  # 4 trials: no interval ("n too small")
    assert row["factoredness"] == np.mean(0.8 + 0.001 * np.arange(4)) and row["trials"] == 4
    row = study.points(_trials({10: 0.8}, {10: 0.7}, n=12), n_boot=500).iloc[0]
    assert row["ratio_lo"] <= row["ratio"] <= row["ratio_hi"] and row["fac_lo"] <= row["factoredness"] <= row["fac_hi"]


def test_correlations_follow_the_data():
    sizes = [5, 10, 20, 50, 100]
    up = _trials(dict(zip(sizes, [0.9, 0.8, 0.7, 0.6, 0.5])), dict(zip(sizes, [0.95, 0.85, 0.75, 0.65, 0.55])))
    c = study.correlations(up, n_boot=200).set_index("correlation")
    assert c.loc["pearson", "r"] > 0.99 and c.loc["spearman", "r"] == pytest.approx(1.0)
    assert c.loc["spearman", "lo"] <= 1.0 and c.loc["pearson", "points"] == 5
    down = _trials(dict(zip(sizes, [0.9, 0.8, 0.7, 0.6, 0.5])), dict(zip(sizes, [0.55, 0.65, 0.75, 0.85, 0.95])))
    assert study.correlations(down, n_boot=50).set_index("correlation").loc["spearman", "r"] == pytest.approx(-1.0)


def test_empty_study_gives_nan_not_an_error():
    empty = pd.DataFrame(columns=["size", "hidden", "reward", "seed", "G", *study.MEASURES])
    assert study.points(empty).empty
    assert study.correlations(empty, n_boot=10)["r"].isna().all()
