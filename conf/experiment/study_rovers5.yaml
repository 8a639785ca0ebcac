# @package _global_
# Factoredness study, 5 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50).
defaults:
  - override /domain: rover

domain:
  n_rovers: 5
  n_pois: 5
  world_size: 20.3
labels:
  study_size: 5
