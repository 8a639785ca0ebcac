# @package _global_
# The paper's population and episode, 200 generations: a few minutes for 10 rovers.
learner:
  generations: 200
log_every: 10
