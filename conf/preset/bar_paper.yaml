# @package _global_
# Paper Sec. 5.1: 1000 agents, 10 nights, capacity 10, 500,000 steps.
domain:
  n_agents: 1000
  n_nights: 10
  capacity: 10.0
learner:
  steps: 500000
log_every: 1000
