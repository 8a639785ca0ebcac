# @package _global_
# The paper's bar (1000 agents, 10 nights) for a fifth of its steps: seconds per trial.
learner:
  steps: 100000
