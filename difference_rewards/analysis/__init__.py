"""Analysis: reading runs back (``runs``), the figures' statistics (``stats``), plots
and tables (``plots``) and the factoredness-performance study (``study``).

The names the notebooks use are re-exported here: ``from difference_rewards import analysis``.
"""
from .plots import markdown_table, plot_curves
from .runs import converged_by, load_curves, trial_histories
from .stats import (MIN_INTERVAL_N, PAIRS, bootstrap_ratio, converged, interval_text, label, learning_speed, mean_sem,
                    summary, tail_mean)

__all__ = ["MIN_INTERVAL_N", "PAIRS", "bootstrap_ratio", "converged", "converged_by", "interval_text", "label", "learning_speed", "load_curves",
           "markdown_table", "mean_sem", "plot_curves", "summary", "tail_mean", "trial_histories"]
