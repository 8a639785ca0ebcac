# SLURM through Hydra's submitit launcher: one array job per sweep, one task per job.
# dr-train -m hydra/launcher=slurm hydra.launcher.partition=cpu tracking=server ...
# Each job is one dr-train job (its trials batched inside); a job's torch runs on one
# thread, so one CPU per task is what it uses.
defaults:
  - submitit_slurm
  - _self_
_target_: hydra_plugins.dr_launchers.launchers.SlurmLauncher  # waits for every job (difference_rewards/cluster)
partition: null            # your cluster's partition (hydra.launcher.partition=...)
timeout_min: 180           # per job; a paper Figure 4 job (1 trial, 100 rovers) needs about 1 h (README)
cpus_per_task: 1
gpus_per_node: 0           # with device=cuda: 1
tasks_per_node: 1
nodes: 1
mem_gb: 8
array_parallelism: 64      # jobs of one sweep running at once
max_num_timeout: 3         # requeue a job that hit timeout_min; it resumes from its checkpoint
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
setup: []                  # shell lines run before each job, e.g. ["source ~/venvs/dr/bin/activate"]
additional_parameters: {}  # any other sbatch option, e.g. {account: mylab}
