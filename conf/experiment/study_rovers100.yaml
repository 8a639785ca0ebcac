# @package _global_
# Factoredness study, 100 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50).
defaults:
  - override /domain: rover

domain:
  n_rovers: 100
  n_pois: 100
  world_size: 50.0
labels:
  study_size: 100
