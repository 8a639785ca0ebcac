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
tracking_uri = None  # None: the default store (config.tracking.DEFAULT_URI)
out_dir = "analysis/out"

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import seaborn as sns

from difference_rewards import analysis
from difference_rewards.analysis import study
from difference_rewards.commands.sweep import sweep_context

spec, name, tracking_uri, out = sweep_context(sweep, scale, tracking_uri, out_dir)
trials = study.trials(tracking_uri, name)
trials.to_csv(out / f"{name}-trials.csv", index=False)
print(f"{name}: {len(trials)} trials;", trials.groupby(["reward", "size"]).size().to_dict())

# %% [markdown]
# Two factoredness measurements per trained D_hat run: on states drawn uniformly over
# the world (the paper's Sec. 5.4, metric `factoredness`) and on the states the
# trained team actually visits (`visited/factoredness`, from
# `dr-factoredness --experiment <name> --states visited`; NaN where not measured).

# %%
import pandas as pd

readings = {"factoredness": "uniform states (Sec. 5.4)", "visited_factoredness": "visited states"}
readings = {k: v for k, v in readings.items() if trials[k].notna().any()} or {"factoredness": readings["factoredness"]}
pts = {k: study.points(trials, fac=k) for k in readings}
corr = pd.concat([study.correlations(trials, fac=k) for k in readings], ignore_index=True)
for k, p in pts.items():
    p.to_csv(out / f"{name}-points{'' if k == 'factoredness' else '-visited'}.csv", index=False)
corr.to_csv(out / f"{name}-correlations.csv", index=False)
with open(out / f"{name}-table.md", "w") as f:
    for k, p in pts.items():
        f.write(f"### factoredness on {readings[k]}\n\n" + analysis.markdown_table(p) + "\n")
    f.write(analysis.markdown_table(corr))
for k, p in pts.items():
    print(readings[k]); print(p.to_string(index=False))
print(corr.to_string(index=False))

# %%
def bar(mid, lo, hi):
    """An interval as errorbar lengths; none (0) where it was not computed (n too small)."""
    return np.nan_to_num([np.subtract(mid, lo), np.subtract(hi, mid)], nan=0.0).reshape(2, -1)


sns.set_theme(style="whitegrid", context="paper")
fig, axes = plt.subplots(1, len(pts) + 2, figsize=(4 * (len(pts) + 2), 3.6))
any_pts = next(iter(pts.values()))
markers = {h: m for h, m in zip(sorted(any_pts["hidden"].unique()), "os^D")}
palette = sns.color_palette("viridis", n_colors=max(1, any_pts["size"].nunique()))
colours = {s: palette[i] for i, s in enumerate(sorted(any_pts["size"].unique()))}
for ax, (k, p) in zip(axes, pts.items()):
    for row in p.itertuples():
        ax.errorbar(row.factoredness, row.ratio,
                    xerr=bar(row.factoredness, row.fac_lo, row.fac_hi),
                    yerr=bar(row.ratio, row.ratio_lo, row.ratio_hi), fmt=markers[row.hidden],
                    color=colours[row.size], capsize=2, label=f"{row.size} rovers, {row.hidden} hidden")
    ax.scatter([0.94, 0.78], [0.88, 0.79], marker="*", s=120, color="red", label="paper (10, 100 rovers)", zorder=5)
    ax.set_xlabel(f"factoredness of $\\hat{{G}}$, {readings[k]}")
    ax.set_ylabel("$\\hat{D}$ / $D$ (converged $G$)")
    r = corr[corr["factoredness"] == k].set_index("correlation")
    ax.set_title(f"Pearson {r.loc['pearson', 'r']:.2f}, Spearman {r.loc['spearman', 'r']:.2f}")
    ax.legend(fontsize=5, loc="best")
ax = axes[len(pts)]
for k, p in pts.items():
    for hidden, g in p.groupby("hidden"):
        g = g.sort_values("size")
        ax.errorbar(g["size"], g["factoredness"], yerr=bar(g["factoredness"], g["fac_lo"], g["fac_hi"]),
                    marker=markers[hidden], capsize=2, label=f"{readings[k]}, {hidden} hidden")
ax.set_xscale("log"); ax.set_xlabel("rovers (= POIs)"); ax.set_ylabel("factoredness of $\\hat{G}$"); ax.legend(fontsize=6)
ax = axes[len(pts) + 1]
for hidden, g in any_pts.groupby("hidden"):
    g = g.sort_values("size")
    ax.errorbar(g["size"], g["ratio"], yerr=bar(g["ratio"], g["ratio_lo"], g["ratio_hi"]),
                marker=markers[hidden], capsize=2, label=f"{hidden} hidden")
ax.set_xscale("log"); ax.set_xlabel("rovers (= POIs)"); ax.set_ylabel("$\\hat{D}$ / $D$"); ax.legend(fontsize=7)
fig.suptitle(f"{spec['title']} ({scale} scale); bars: 95% bootstrap intervals where n >= "
             f"{analysis.MIN_INTERVAL_N} trials, none where n is too small", fontsize="small")
fig.tight_layout()
for ext in ("png", "pdf"):  # the PNG at print resolution, beside the vector PDF
    fig.savefig(out / f"{name}.{ext}", dpi=300)
