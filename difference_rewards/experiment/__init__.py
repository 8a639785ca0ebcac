"""One job's work, Hydra-free: build the components a config names and run them.

    from difference_rewards import Config, Experiment
    result = Experiment(Config()).run()          # no tracking
    result.curve["G"]                             # [n_logs, trials]

``experiment``: :class:`Experiment` and its :class:`Result`; ``checkpoints``: the
full-state checkpoints a job resumes from; ``measure``: factoredness and
learnability of a job's setting; ``threads``: how many threads a torch learner runs
on; ``faults``: the fault injection of the resilience tests. Recording a job
(``tracking``) and running it under Hydra (``runtime``) are the layers above.
"""
from .experiment import Experiment, Result

__all__ = ["Experiment", "Result"]
