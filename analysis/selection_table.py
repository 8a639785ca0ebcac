# %% [markdown]
# # Readings with their selection quality
#
# Per finished run of an experiment: converged G (mean of the last 10% of logged
# points per trial) with a 95% interval over trials, its ratio to the G and D runs of
# the same domain setting (95% percentile-bootstrap interval, trials resampled), and the selection quality (measures/selection.py)
# of the run's reward reading (D_hat, or the fitness critic: FC) and of G and D on the
# same trained populations. Run with
# `python analysis/selection_table.py <store uri> <experiment> [final|fresh]`: the
# runs whose selection measure scored the trained populations (`final`, the default)
# or the initial ones (`measure.selection_at=fresh`).

# %%
import sys

import numpy as np
from mlflow.tracking import MlflowClient

from difference_rewards.analysis import bootstrap_ratio
from difference_rewards.config.digest import ADDED_LATER
from difference_rewards.tracking.preflight import TrackingStoreError, require_store

if not 3 <= len(sys.argv) <= 4:
    sys.exit("usage: python analysis/selection_table.py <store uri> <experiment> [final|fresh]")
uri, experiment = sys.argv[1], sys.argv[2]
scored = sys.argv[3] if len(sys.argv) > 3 else "final"
if scored not in ("final", "fresh"):
    sys.exit(f"error: the populations scored are 'final' or 'fresh', got {scored!r}")
try:
    require_store(uri)  # a misspelt sqlite path is refused, not created empty
except TrackingStoreError as e:
    sys.exit(f"error: {e}")
c = MlflowClient(uri)
found = c.get_experiment_by_name(experiment)
if found is None:
    sys.exit(f"error: no experiment {experiment!r} in {uri}")
runs = [r for r in c.search_runs([found.experiment_id])
        if r.info.status == "FINISHED" and "reward.name" in r.data.params
        and r.data.params.get("measure.selection_at", "final") == scored]
if not runs:
    sys.exit(f"error: experiment {experiment!r} has no finished run whose selection measure scored the {scored} "
             f"populations")

OWN = {"global": "G", "difference": "D", "dpp": "Dpp", "approx_difference": "D_hat", "fitness_critic": "FC",
       "learned_difference": "D_learned"}  # selection keys
CRITIC_UNUSED = ("approximator.counterfactual_state", "approximator.signal", "approximator.subtract")
READING = ("approximator.scope", "approximator.counterfactual_state", "approximator.signal", "approximator.subtract",
           "approximator.hidden", "approximator.lr", "approximator.counterfactual", "approximator.pooling",
           "approximator.default_action", "approximator.neighbours", "approximator.warmup")
# options added later, at their defaults: runs from before have no such param, so the label leaves them out
AT_DEFAULT = {f"{group}.{key}": str(value) for group, keys in ADDED_LATER.items() for key, value in keys.items()}


def per_seed(run, name):
    """Each trial's converged value of ``name``: mean of its last 10% of points. A job
    of one trial logs ``name`` alone (no ``name/seed_<s>``): its trial is the job's seed."""
    keys = {int(k.rsplit("_", 1)[1]): k for k in run.data.metrics if k.startswith(f"{name}/seed_")}
    if not keys and name in run.data.metrics and run.data.params.get("trials") == "1":
        keys = {int(run.data.params["seed"]): name}
    out = {}
    for seed, key in keys.items():
        h = sorted(c.get_metric_history(run.info.run_id, key), key=lambda m: m.step)
        tail = h[-max(1, len(h) // 10):]
        out[seed] = float(np.mean([m.value for m in tail]))
    return out


def interval(values):
    v = np.asarray(list(values), dtype=float)
    return v.mean(), 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")


rows = []
for r in runs:
    p = r.data.params
    reward = p["reward.name"]
    reading = READING + (("reward.aggregate",) if reward == "fitness_critic" else ())
    label = {"global": "G", "difference": "D"}.get(reward, OWN.get(reward, reward) + " " + ", ".join(
        f"{k.split('.')[1]}={p[k]}" for k in reading if k in p and p[k] != AT_DEFAULT.get(k)
        and not (reward == "fitness_critic" and k in CRITIC_UNUSED)))
    group = (p.get("domain.n_rovers"), p.get("domain.radius", "None"), p.get("learner.action_noise", "0.0"),
             p.get("domain.aggregate", "sum"))
    rows.append(dict(label=label, reward=reward, group=group, G=per_seed(r, "G"),
                     sel={k: per_seed(r, f"selection/{k}") for k in ("G", "D", OWN.get(reward, reward))}))

# one row per reading: the trials of a reading split over several jobs (seed=0,3 trials=3) are pooled
pooled = {}
for row in rows:
    into = pooled.setdefault((row["group"], row["label"]), dict(row, G={}, sel={k: {} for k in row["sel"]}))
    into["G"].update(row["G"])
    for k, v in row["sel"].items():
        into["sel"][k].update(v)
rows = list(pooled.values())

ref = {(row["group"], row["reward"]): np.asarray(list(row["G"].values()), dtype=float) for row in rows
       if row["reward"] in ("global", "difference")}


def ratio(num, den):
    """mean(num) / mean(den) with its 95% bootstrap interval (difference_rewards.analysis)."""
    r, lo, hi = bootstrap_ratio(list(num), den)
    return f"{r:.2f} [{lo:.2f}, {hi:.2f}]"

print("| rovers, radius, action noise, aggregate | reward | converged G (95% CI) | / G | / D | selection: own reward | selection: G | "
      "selection: D |")
print("|---|---|---|---|---|---|---|---|")
for row in sorted(rows, key=lambda x: (x["group"], x["reward"] != "global", x["reward"] != "difference", x["label"])):
    m, ci = interval(row["G"].values())
    g, d = ref.get((row["group"], "global")), ref.get((row["group"], "difference"))
    own = OWN.get(row["reward"], row["reward"])
    sel = {k: interval(v.values()) if v else (float("nan"), float("nan")) for k, v in row["sel"].items()}
    to_g = ratio(row["G"].values(), g) if g is not None else "-"  # no reference run of this setting
    to_d = ratio(row["G"].values(), d) if d is not None else "-"
    print(f"| {', '.join(map(str, row['group']))} | {row['label']} | {m:.1f} +- {ci:.1f} | {to_g} | {to_d} | "
          f"{sel[own][0]:.3f} +- {sel[own][1]:.3f} | {sel['G'][0]:.3f} +- {sel['G'][1]:.3f} | "
          f"{sel['D'][0]:.3f} +- {sel['D'][1]:.3f} |")
