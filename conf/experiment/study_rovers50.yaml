# @package _global_
# Factoredness study, 50 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50).
defaults:
  - override /domain: rover

domain:
  n_rovers: 50
  n_pois: 50
  world_size: 40.6
labels:
  study_size: 50
