# @package _global_
# Paper Sec. 5.2: population 25, 25 steps, 3000 generations (5.3: 5000 for 100 rovers).
learner:
  generations: 3000
  population_size: 25
log_every: 10
