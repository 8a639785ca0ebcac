# D_i = G_hat(x) - G_hat(x without i) under a learned model of G over the joint state
# (Proper and Tumer, AAMAS 2012). Its model is the domain's joint model,
# approximator=joint_<domain>: joint_bar (an MLP over the nights' attendance) or
# joint_rover (a sum-pooled Deep Sets model over the rovers).
defaults:
  - /schema/reward/learned_difference@_here_
  - override /approximator@_global_.approximator: joint_${domain}
  - _self_
