# D_hat: G minus the agent's private approximation G_hat_i at the counterfactual (Eq. 3).
defaults:
  - schema_approx_difference
  - _self_
