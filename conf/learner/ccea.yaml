# Cooperative coevolution (Algorithm 3), paper-notes rows 10-13.
# Defaults: CCEAConfig (difference_rewards/learners/configs.py).
defaults:
  - schema_ccea
  - _self_
