# Private two-layer network G_hat_i(s_i, a_i) per individual (Alg. 3), SGD online.
defaults:
  - schema_mlp
  - _self_
hidden: 16
lr: 0.01
init_std: 0.1
scope: individual             # individual | population (paper-notes row 4)
counterfactual_state: zero    # zero | actual (row 3); c_a is the zero move
