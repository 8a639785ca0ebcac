# Private two-layer network G_hat_i(s_i, a_i) per individual (Alg. 3), SGD online.
# Defaults: MLPApproximatorConfig (difference_rewards/approximators/configs.py).
defaults:
  - /schema/approximator/mlp@_here_
  - _self_
