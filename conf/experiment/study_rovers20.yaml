# @package _global_
# Factoredness study, 20 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50).
defaults:
  - override /domain: rover

domain:
  n_rovers: 20
  n_pois: 20
  world_size: 30.8
labels:
  study_size: 20
