# One sum-pooled (Deep Sets) model G_hat(z) of G_t over the rovers' positions per
# trial, for reward=learned_difference. Defaults: PooledModelConfig
# (difference_rewards/approximators/configs.py).
defaults:
  - /schema/approximator/joint_rover@_here_
  - _self_
