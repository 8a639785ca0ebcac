# @package _global_
# Seconds: for tests and CI.
learner:
  steps: 300
log_every: 50
