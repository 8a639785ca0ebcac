# %% [markdown]
# # Learning curves of one paper experiment
#
# Reads the runs of sweep `sweep` at `scale` (MLflow experiment `<sweep>-<scale>`),
# plots the mean G per reward with a +-1 SEM band (the paper's error bars), and
# tabulates converged performance, the paper's ratios with 95% bootstrap intervals
# (only where each group has at least 10 trials: "n too small" otherwise),
# and the steps (or generations) to 90% of the final value.
# `dr-figures <sweep> --scale <scale>` executes this notebook headless.

# %% tags=["parameters"]
sweep = "figure3"
scale = "smoke"
tracking_uri = None  # None: the default store (config.tracking.DEFAULT_URI)
out_dir = "analysis/out"

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import seaborn as sns

from difference_rewards import analysis
from difference_rewards.commands.sweep import sweep_context

spec, name, tracking_uri, out = sweep_context(sweep, scale, tracking_uri, out_dir)
curves = analysis.load_curves(tracking_uri, name)
print(f"{name}: {curves.groupby('reward')['seed'].nunique().to_dict()} trials per reward "
      f"(the paper ran {spec['paper_trials']})")

# %%
sns.set_theme(style="whitegrid", context="paper")
fig, ax = plt.subplots(figsize=(5, 3.4))
analysis.plot_curves(curves, ax, xlabel=spec["x"].capitalize() + "s")
ax.set_title(f"{spec['title']}\n({scale} scale)", fontsize="medium")
fig.tight_layout()
for ext in ("png", "pdf"):  # the PNG at print resolution, beside the vector PDF
    fig.savefig(out / f"{name}.{ext}", dpi=300)

# %%
tables = analysis.summary(curves)
tables["per_reward"].to_csv(out / f"{name}-converged.csv", index=False)
tables["ratios"].to_csv(out / f"{name}-ratios.csv", index=False)
with open(out / f"{name}-table.md", "w") as f:
    f.write(analysis.markdown_table(tables["per_reward"]) + "\n")
    f.write(analysis.markdown_table(tables["ratios"].drop(columns=["ci_low", "ci_high"])))
print(tables["per_reward"].to_string(index=False))
print(tables["ratios"].to_string(index=False))
