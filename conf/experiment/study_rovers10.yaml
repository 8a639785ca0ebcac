# @package _global_
# Factoredness study, 10 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50).
defaults:
  - override /domain: rover

domain:
  n_rovers: 10
  n_pois: 10
  world_size: 25.0
labels:
  study_size: 10
