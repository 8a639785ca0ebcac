# @package _global_
# Paper Sec. 5.2: population 25, 25 steps; the generations (3000, or 5000 for 100
# rovers, Sec. 5.3) come from the learner or the pinned experiment.
learner:
  population_size: 25
log_every: 10
