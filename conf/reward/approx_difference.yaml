# D_hat: G minus the agent's private approximation G_hat_i at the counterfactual (Eq. 3).
defaults:
  - /schema/reward/approx_difference@_here_
  - _self_
