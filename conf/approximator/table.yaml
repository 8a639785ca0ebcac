# Private vector G_hat_i(a) per agent (Eq. 4), D_hat = G - G_hat_i(c) (Eq. 5).
# Defaults: TableApproximatorConfig (difference_rewards/approximators/configs.py).
defaults:
  - /schema/approximator/table@_here_
  - _self_
