# The default: Hydra's joblib launcher, one job per core of this machine (2 here).
# Other launchers: hydra/launcher=slurm (a cluster), hydra/launcher=slurm_local (rehearsal).
defaults:
  - joblib
  - _self_
n_jobs: 2
