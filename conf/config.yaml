# dr-train's primary config. Each group below is one swappable axis; its options are
# conf/<group>/<option>.yaml, each extending a typed schema (difference_rewards/*/configs.py).
defaults:
  - schema_config
  # learner and approximator come before domain: a domain's file picks its own
  # defaults for them (rover -> ccea, mlp), and Hydra applies such overrides only
  # to groups listed earlier
  - learner: value_table
  - approximator: table
  - domain: bar
  - reward: approx_difference
  - tracking: sqlite
  - scale: quick
  - experiment: null
  # the scale's budget for the chosen domain, conf/preset/<domain>_<scale>.yaml, last:
  # `experiment=rover100_paper scale=quick` runs that setting on the quick budget
  - preset@_global_: ${domain}_${scale}
  - override hydra/launcher: cores   # joblib, 2 jobs; conf/hydra/launcher/ has slurm too
  - override hydra/sweeper: checked  # the basic sweeper, checking its jobs compose in seconds
  - _self_

hydra:
  job:
    chdir: false
  help:  # dr-train --help: the groups, options and keys, from the registry (config/reference.py)
    template: ${dr_help:}
  callbacks:
    mlflow:
      _target_: difference_rewards.runtime.sweep.MlflowSweepCallback
