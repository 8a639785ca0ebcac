# D_i = G_hat(x) - G_hat(x without i) under a learned model of G over the joint state
# (Proper and Tumer, AAMAS 2012); its model is approximator=joint_mlp.
defaults:
  - /schema/reward/learned_difference@_here_
  - override /approximator@_global_.approximator: joint_mlp
  - _self_
