# @package _global_
# Algorithm 2 exactly as printed (paper-notes rows 1-2): x <- a*x + (1-a)*y for both
# tables, and D_hat subtracts the entry of the action taken.
defaults:
  - override /domain: bar
  - override /learner: value_table
  - override /approximator: table

learner:
  ema: algorithm2
approximator:
  ema: algorithm2
  counterfactual: taken
tracking:
  experiment: bar-algorithm2-literal
