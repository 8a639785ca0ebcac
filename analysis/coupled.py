# %% [markdown]
# # Tightly coupled rovers: G, D, D++, D_hat and the learned difference
#
# Reads the runs of sweep `sweep` at `scale` (MLflow experiment `<sweep>-<scale>`,
# `sweeps/coupled.yaml`). Per coupling: the mean G per reward with a +-1 SEM band,
# converged G (mean of the last 10% of each trial's logged points) with a 95% interval
# over trials (1.96 SEM), its ratios to G and to D (95% percentile bootstrap, trials
# resampled, from 10 trials a group), and the selection quality (measures/selection.py)
# of every reading on the trained populations of each run and on the initial ones (the
# one-generation runs with `measure.selection_at=fresh`). Last, the D++ paper's ordering
# (D++ above D above G at coupling 3), and whether the intervals hold it.
# `dr-figures coupled --scale <scale>` executes this notebook headless.

# %% tags=["parameters"]
sweep = "coupled"
scale = "smoke"
tracking_uri = None  # None: the default store (config.tracking.DEFAULT_URI)
out_dir = "analysis/out"

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns

from difference_rewards import analysis
from difference_rewards.commands.sweep import sweep_context

spec, name, tracking_uri, out = sweep_context(sweep, scale, tracking_uri, out_dir)
PARAMS = ("domain.coupling", "measure.selection_at", "learner.generations")
REWARDS = ("global", "difference", "dpp", "approx_difference", "learned_difference")
READINGS = {"G": "G", "D": "D", "Dpp": "D++", "D_hat": "D_hat", "D_learned": "D_learned"}  # selection keys
curves = analysis.load_curves(tracking_uri, name, params=PARAMS)
curves = curves.assign(coupling=curves["domain.coupling"].fillna("1").astype(int))
trained = curves[(curves["measure.selection_at"].fillna("final") == "final") & (curves["learner.generations"] != "1")]
couplings = sorted(trained["coupling"].unique())
print(f"{name}: couplings {couplings}; trials per coupling and reward:")
print(trained.groupby(["coupling", "reward"])["seed"].nunique().unstack().to_string())

# %%
sns.set_theme(style="whitegrid", context="paper")
for k in couplings:
    fig, ax = plt.subplots(figsize=(5, 3.4))
    analysis.plot_curves(trained[trained.coupling == k], ax, xlabel=spec["x"].capitalize() + "s", rewards=REWARDS)
    ax.set_title(f"{spec['title']}\ncoupling {k} ({scale} scale)", fontsize="medium")
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(out / f"{name}-k{k}.{ext}", dpi=300)
    plt.close(fig)

# %%
rows, ratios = [], []
for k in couplings:
    conv = analysis.converged(trained[trained.coupling == k])
    values = {r: conv.loc[conv.reward == r, "value"].to_numpy() for r in REWARDS}
    for r in REWARDS:
        v = values[r]
        half = 1.96 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else float("nan")
        rows.append({"coupling": k, "reward": analysis.label(r), "trials": v.size,
                     "converged G": float(v.mean()) if v.size else float("nan"), "95% half-width": half})
    for r in REWARDS:
        for base in ("global", "difference"):
            if r == base or (r, base) == ("global", "difference"):
                continue
            ratio, lo, hi = analysis.bootstrap_ratio(values[r], values[base])
            ratios.append({"coupling": k, "ratio": f"{analysis.label(r)}/{analysis.label(base)}", "value": ratio,
                           "95% interval": analysis.interval_text(lo, hi, min(values[r].size, values[base].size)),
                           "ci_low": lo, "ci_high": hi})
per_reward, ratios = pd.DataFrame(rows), pd.DataFrame(ratios)
per_reward.to_csv(out / f"{name}-converged.csv", index=False)
ratios.to_csv(out / f"{name}-ratios.csv", index=False)
print(per_reward.to_string(index=False))
print(ratios.drop(columns=["ci_low", "ci_high"]).to_string(index=False))


# %%
def selection(scored: str) -> pd.DataFrame:
    """Mean selection quality per coupling, run reward and reading (+- 1.96 SE over
    trials) on the ``scored`` populations (final: trained; fresh: initial)."""
    out_rows = []
    for key, reading in READINGS.items():
        sel = analysis.load_curves(tracking_uri, name, metric=f"selection/{key}", params=PARAMS)
        if sel.empty:
            continue
        sel = sel[sel["measure.selection_at"].fillna("final") == scored]
        sel = sel.assign(coupling=sel["domain.coupling"].fillna("1").astype(int))
        last = sel.sort_values("step").groupby(["coupling", "reward", "seed"])["value"].last().reset_index()
        for (k, r), g in last.groupby(["coupling", "reward"]):
            v = g["value"].to_numpy()
            out_rows.append({"coupling": k, "run": analysis.label(r), "reading": reading, "trials": v.size,
                             "selection": v.mean(),
                             "+-": 1.96 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else float("nan")})
    return pd.DataFrame(out_rows, columns=["coupling", "run", "reading", "trials", "selection", "+-"])


sel_trained, sel_fresh = selection("final"), selection("fresh")
sel_trained.to_csv(out / f"{name}-selection-trained.csv", index=False)
sel_fresh.to_csv(out / f"{name}-selection-fresh.csv", index=False)
print(sel_trained.to_string(index=False))
print(sel_fresh.to_string(index=False))

# %%
# the D++ paper's ordering at its coupling (3): D++ above D above G
k = max(couplings)
at = per_reward[per_reward.coupling == k].set_index("reward")
checks = []
for hi_r, lo_r in (("Dpp", "D"), ("D", "G"), ("Dpp", "G")):
    r = ratios[(ratios.coupling == k) & (ratios.ratio == f"{hi_r}/{lo_r}")]
    lo = float(r["ci_low"].iloc[0]) if len(r) else float("nan")
    value = float(r["value"].iloc[0]) if len(r) else float("nan")
    verdict = ("holds (interval above 1)" if lo > 1 else "above 1, interval includes 1" if value > 1
               else "does not hold" if np.isfinite(value) else "not measured")
    checks.append({"coupling": k, "claim": f"{READINGS.get(hi_r, hi_r)} > {READINGS.get(lo_r, lo_r)}",
                   "ratio": value, "verdict": verdict})
ordering = pd.DataFrame(checks)
print(ordering.to_string(index=False))

# %%
with open(out / f"{name}-table.md", "w") as f:
    f.write(analysis.markdown_table(per_reward) + "\n")
    f.write(analysis.markdown_table(ratios.drop(columns=["ci_low", "ci_high"])) + "\n")
    f.write("Selection on the trained populations\n\n" + analysis.markdown_table(sel_trained) + "\n")
    f.write("Selection on the initial populations\n\n" + analysis.markdown_table(sel_fresh) + "\n")
    f.write(analysis.markdown_table(ordering))
