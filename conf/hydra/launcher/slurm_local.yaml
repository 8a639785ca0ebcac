# submitit's local executor: jobs run as separate processes on this machine, exactly
# as they would on SLURM (pickled task, submitit folder, logs) - for rehearsing a
# cluster sweep and for the tests. dr-train -m hydra/launcher=slurm_local ...
defaults:
  - submitit_local
  - _self_
_target_: hydra_plugins.dr_launchers.launchers.LocalLauncher  # waits for every job (difference_rewards/cluster)
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
nodes: 1
mem_gb: 4
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
