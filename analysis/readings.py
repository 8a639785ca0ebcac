# %% [markdown]
# # Readings side by side
#
# Converged G (mean of the last 10% of logged points) per setting of the swept
# options, with the standard error over trials. Run with
# `python analysis/readings.py <experiment> <param> [<param> ...]`, e.g.
# `python analysis/readings.py rover10-readings approximator.scope approximator.counterfactual_state`.

# %%
import sys

import numpy as np

from difference_rewards import analysis
from difference_rewards.config.tracking import DEFAULT_URI

experiment, params = sys.argv[1], sys.argv[2:]
df = analysis.converged_by(DEFAULT_URI, experiment, params)
table = (
    df.groupby(["reward", *params])["value"]
    .agg(converged="mean", sem=lambda v: v.std(ddof=1) / np.sqrt(len(v)), trials="count")
    .reset_index()
)
print(analysis.markdown_table(table))
