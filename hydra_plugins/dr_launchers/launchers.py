"""Hydra's submitit launchers, waiting for every job of a sweep (difference_rewards.cluster).

Hydra finds launchers only in the ``hydra_plugins`` namespace, so these thin subclasses
live here; what they do is in ``difference_rewards/cluster/launch.py``.
"""
from difference_rewards.cluster.launch import launch
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import LocalLauncher as _Local
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher as _Slurm


class _EveryJob:
    def launch(self, job_overrides, initial_job_idx):
        return launch(self, self._EXECUTOR, job_overrides, initial_job_idx)


class SlurmLauncher(_EveryJob, _Slurm):
    """``hydra/launcher=slurm``: one array job per sweep on a SLURM cluster."""


class LocalLauncher(_EveryJob, _Local):
    """``hydra/launcher=slurm_local``: submitit's local executor, a rehearsal of a cluster sweep."""
