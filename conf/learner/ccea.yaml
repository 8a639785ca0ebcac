# Cooperative coevolution (Algorithm 3), paper-notes rows 10-13.
# Defaults: CCEAConfig (difference_rewards/learners/configs.py).
defaults:
  - /schema/learner/ccea@_here_
  - _self_
