# Continuous rover domain (paper Sec. 4.2); the defaults (RoverConfig in
# difference_rewards/domains/configs.py) are the paper's 10-rover setting.
# Choosing it also chooses its learner and approximator (override them after, if you like).
defaults:
  - /schema/domain/rover@_here_
  - override /learner@_global_.learner: ccea
  - override /approximator@_global_.approximator: mlp
  - _self_
