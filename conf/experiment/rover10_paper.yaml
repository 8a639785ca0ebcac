# @package _global_
# The paper's Figure 3 setting (Sec. 5.2), one trial: 10 rovers, 10 POIs, 25x25,
# population 25, 25 steps, 3000 generations.
defaults:
  - override /domain: rover
  - override /scale: paper

domain:
  n_rovers: 10
  n_pois: 10
  world_size: 25.0
learner:
  generations: 3000
tracking:
  experiment: figure3-rover10
