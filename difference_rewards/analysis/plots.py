"""Plots and tables of the figures."""
from __future__ import annotations

import numpy as np
import pandas as pd
import seaborn as sns

from ..options import math_label
from .stats import REWARDS, label, mean_sem


def plot_curves(curves: pd.DataFrame, ax, xlabel: str, ylabel: str = "$G$ (system performance)", rewards=REWARDS):
    """Mean curve per reward with a +-1 SEM band; the legend says so and gives each
    curve's trials (n); labels are mathtext ($G$, $D$, $\\hat{D}$)."""
    stats = mean_sem(curves)
    palette = sns.color_palette("colorblind", len(rewards))
    for color, r in zip(palette, rewards):
        s = stats[stats.reward == r].sort_values("step")
        if s.empty:
            continue
        n = int(curves.loc[curves.reward == r, "seed"].nunique())
        ax.plot(s["step"], s["mean"], color=color, label=f"{math_label(label(r))} (n = {n})")
        band = s["sem"].fillna(0)
        ax.fill_between(s["step"], s["mean"] - band, s["mean"] + band, color=color, alpha=0.25, linewidth=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(frameon=False, title="mean $\\pm$ 1 SEM over n trials", title_fontsize="small")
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
