"""The learned difference beside G and D: converged G, ratios and learning curves.

Reads the runs of one MLflow experiment that holds ``reward=global``, ``difference``
and ``learned_difference`` runs of one setting (a sweep such as the one below), and
writes to ``--out``: the learning curves (mean G per reward, +-1 SEM band), the
converged G per reward (the mean of each trial's last tenth of points), the ratios
D_learned/D, D_learned/G and D/G with 95% percentile-bootstrap intervals (trials
resampled; shown from 10 trials a group, or ``--interval-from``), and the model's fit, its differences' agreement with
D and, where the runs measured them, the selection, factoredness and learnability at
the end, as means over trials.

    dr-train -m experiment=rover10_paper reward=global,difference,learned_difference trials=10 \\
        tracking.experiment=rover10-learned
    python analysis/learned_difference.py --experiment rover10-learned --out analysis/out
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from difference_rewards import analysis  # noqa: E402
from difference_rewards.config.tracking import DEFAULT_URI, store_uri  # noqa: E402

REWARDS = ("global", "difference", "learned_difference")
PAIRS = (("learned_difference", "difference"), ("learned_difference", "global"), ("difference", "global"))
END_METRICS = ("model_r2", "model_mse", "D_hat_error", "D_hat_sign_agreement", "selection/G", "selection/D",
               "selection/D_learned", "factoredness", "learnability")


def end_values(tracking_uri: str, experiment: str) -> pd.DataFrame:
    """Per reward, the mean over trials of each of END_METRICS at each trial's last point."""
    rows = []
    for metric in END_METRICS:
        frame = analysis.load_curves(tracking_uri, experiment, metric)
        if frame.empty:
            continue
        last = frame.sort_values("step").groupby(["reward", "seed"]).tail(1)
        for reward, group in last.groupby("reward"):
            rows.append({"reward": analysis.label(reward), "metric": metric, "mean": float(group["value"].mean()),
                         "trials": int(group["seed"].nunique())})
    return pd.DataFrame(rows, columns=["reward", "metric", "mean", "trials"])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", required=True, help="the MLflow experiment holding the runs")
    ap.add_argument("--tracking-uri", default=None, help="the store (default: the default sqlite store)")
    ap.add_argument("--out", default="analysis/out", help="folder for the figure and tables")
    ap.add_argument("--title", default=None)
    ap.add_argument("--interval-from", type=int, default=analysis.MIN_INTERVAL_N, metavar="N",
                    help="show the ratios' bootstrap intervals from N trials a group (default %(default)s; "
                         "fewer trials give a rougher interval)")
    args = ap.parse_args(argv)
    uri = store_uri(args.tracking_uri or DEFAULT_URI)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).is_file():
        print(f"error: no store at {uri}", file=sys.stderr)  # (reading would create an empty one)
        sys.exit(2)
    curves = analysis.load_curves(uri, args.experiment)
    if curves.empty:
        print(f"error: experiment {args.experiment!r} has no runs with a G curve in {uri}", file=sys.stderr)
        sys.exit(2)
    x = "Generations" if curves["step"].max() < 50_000 else "Steps"
    out = Path(args.out) / args.experiment
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5, 3.4))
    analysis.plot_curves(curves, ax, xlabel=x, rewards=REWARDS)
    ax.set_title(args.title or args.experiment, fontsize="medium")
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(out / f"{args.experiment}.{ext}", dpi=300)
    tables = analysis.summary(curves, rewards=REWARDS, pairs=PAIRS, min_n=args.interval_from)
    ends = end_values(uri, args.experiment)
    text = "\n\n".join([analysis.markdown_table(tables["per_reward"]),
                        analysis.markdown_table(tables["ratios"].drop(columns=["ci_low", "ci_high"])),
                        analysis.markdown_table(ends.pivot(index="metric", columns="reward", values="mean")
                                                .reset_index()) if not ends.empty else ""])
    (out / f"{args.experiment}-table.md").write_text(text + "\n")
    print(text)
    print(f"\nwrote {out}/{args.experiment}.png, .pdf and -table.md")


if __name__ == "__main__":
    main()
