# @package _global_
# Factoredness study, 10 rovers: POIs = rovers, world side 25 (N/10)^log10(2), which
# passes through the paper's two settings (10 -> 25x25, 100 -> 50x50). Here the
# sizes are the schema defaults (10 rovers, 10 POIs, 25x25).
defaults:
  - override /domain: rover

labels:
  study_size: 10
