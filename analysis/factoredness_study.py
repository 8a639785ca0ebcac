# %% [markdown]
# # Factoredness and performance across system sizes
#
# The paper (Sec. 5.4, 7) saw two points: 94% factored -> 88% of D's performance
# (10 rovers), 78% -> 79% (100 rovers), and called the link the most interesting
# open question. This notebook reads the `factoredness` sweep (MLflow experiment
# `factoredness-<scale>`): rover systems of 5 to 100 rovers, D_hat at two
# approximator capacities and D, each trained run measured by `dr-factoredness`'s
# sampler. It plots D_hat/D against the factoredness of the trained approximations
# (95% bootstrap intervals on both), reports Pearson and Spearman correlations with
# bootstrap intervals, and how both move with size.
# `dr-figures factoredness --scale <scale>` executes it headless.

# %% tags=["parameters"]
sweep = "factoredness"
scale = "smoke"
tracking_uri = "sqlite:///mlflow.db"
out_dir = "analysis/out"

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import seaborn as sns

from difference_rewards import analysis, study
from difference_rewards.sweeps import experiment_name

name = experiment_name(sweep, scale)
out = Path(out_dir) / name
out.mkdir(parents=True, exist_ok=True)
trials = study.trials(tracking_uri, name)
trials.to_csv(out / f"{name}-trials.csv", index=False)
print(f"{name}: {len(trials)} trials;", trials.groupby(["reward", "size"]).size().to_dict())

# %%
pts = study.points(trials)
corr = study.correlations(trials)
pts.to_csv(out / f"{name}-points.csv", index=False)
corr.to_csv(out / f"{name}-correlations.csv", index=False)
with open(out / f"{name}-table.md", "w") as f:
    f.write(analysis.markdown_table(pts) + "\n" + analysis.markdown_table(corr))
print(pts.to_string(index=False))
print(corr.to_string(index=False))

# %%
sns.set_theme(style="whitegrid", context="paper")
fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
ax = axes[0]
markers = {h: m for h, m in zip(sorted(pts["hidden"].unique()), "os^D")}
palette = sns.color_palette("viridis", n_colors=max(1, pts["size"].nunique()))
colours = {s: palette[i] for i, s in enumerate(sorted(pts["size"].unique()))}
for row in pts.itertuples():
    ax.errorbar(row.factoredness, row.ratio, xerr=[[row.factoredness - row.fac_lo], [row.fac_hi - row.factoredness]],
                yerr=[[row.ratio - row.ratio_lo], [row.ratio_hi - row.ratio]], fmt=markers[row.hidden],
                color=colours[row.size], capsize=2, label=f"{row.size} rovers, {row.hidden} hidden")
ax.scatter([0.94, 0.78], [0.88, 0.79], marker="*", s=120, color="red", label="paper (10, 100 rovers)", zorder=5)
ax.set_xlabel("factoredness of G_hat (trained)")
ax.set_ylabel("D_hat / D (converged G)")
r = corr.set_index("correlation")
ax.set_title(f"Pearson {r.loc['pearson', 'r']:.2f}, Spearman {r.loc['spearman', 'r']:.2f}")
ax.legend(fontsize=6, loc="best")
for ax, col, lo, hi, label in ((axes[1], "factoredness", "fac_lo", "fac_hi", "factoredness of G_hat"),
                               (axes[2], "ratio", "ratio_lo", "ratio_hi", "D_hat / D")):
    for hidden, g in pts.groupby("hidden"):
        g = g.sort_values("size")
        ax.errorbar(g["size"], g[col], yerr=[g[col] - g[lo], g[hi] - g[col]], marker=markers[hidden],
                    capsize=2, label=f"{hidden} hidden")
    ax.set_xscale("log")
    ax.set_xlabel("rovers (= POIs)")
    ax.set_ylabel(label)
    ax.legend(fontsize=7)
fig.tight_layout()
for ext in ("png", "pdf"):
    fig.savefig(out / f"{name}.{ext}", dpi=150)
