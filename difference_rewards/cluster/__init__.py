"""Running a sweep's jobs on a cluster: SLURM through submitit, and its local rehearsal.

``queue.py`` knows a SLURM job's state where the cluster keeps no accounting (submitit
asks ``sacct``); ``launch.py`` submits a sweep as one array job and waits for every job,
so that one job lost to ``scancel``, a node or a time limit costs that job alone. The
Hydra launchers that use them are in ``hydra_plugins/dr_launchers`` (Hydra finds
launchers only in that namespace).
"""
