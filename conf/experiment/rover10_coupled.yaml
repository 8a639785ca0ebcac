# @package _global_
# Tightly coupled rovers (beyond the paper; docs/coupling.md): the Figure 3 world (10
# rovers, 10 POIs, 25x25, population 25, 25 steps, 3000 generations, G summed over
# steps) with the D++ paper's observation: a POI counts while `domain.coupling` rovers
# are within radius 4 of it. One trial.
defaults:
  - override /domain: rover
  - override /scale: paper

domain:
  coupling: 3
  radius: 4.0
tracking:
  experiment: coupled-rover10
