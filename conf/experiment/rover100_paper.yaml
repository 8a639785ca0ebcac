# @package _global_
# The paper's Figure 4 setting (Sec. 5.3), one trial: 100 rovers, 100 POIs, 50x50,
# 5000 generations, all else as Figure 3.
defaults:
  - override /domain: rover
  - override /scale: paper

domain:
  n_rovers: 100
  n_pois: 100
  world_size: 50.0
learner:
  generations: 5000
tracking:
  experiment: figure4-rover100
