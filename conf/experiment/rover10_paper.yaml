# @package _global_
# The paper's Figure 3 setting (Sec. 5.2), one trial: 10 rovers, 10 POIs, 25x25,
# population 25, 25 steps, 3000 generations, which are the schema defaults.
defaults:
  - override /domain: rover
  - override /scale: paper

tracking:
  experiment: figure3-rover10
