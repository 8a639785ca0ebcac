# @package _global_
# Seconds: for tests and CI.
learner:
  generations: 4
  population_size: 4
log_every: 1
