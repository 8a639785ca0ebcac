# One model G_hat(x) of G over the joint state per trial, for reward=learned_difference.
# Defaults: JointModelConfig (difference_rewards/approximators/configs.py).
defaults:
  - /schema/approximator/joint_bar@_here_
  - _self_
