# Stateless value-table RL (Algorithm 2 / Eq. 6), epsilon-greedy (paper-notes row 15).
# Defaults: ValueTableConfig (difference_rewards/learners/configs.py).
defaults:
  - /schema/learner/value_table@_here_
  - _self_
