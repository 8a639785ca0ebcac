# Private vector G_hat_i(a) per agent (Eq. 4), D_hat = G - G_hat_i(c) (Eq. 5).
defaults:
  - schema_table
  - _self_
alpha: 0.1               # alpha1 of the paper
ema: eq                  # eq (Eq. 4) | algorithm2 (paper-notes row 1)
counterfactual: default  # default (Eq. 5) | taken (Algorithm 2) | expected (paper-notes row 2)
default_action: 0        # c: night 0
