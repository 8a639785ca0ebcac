# D: the analytic difference evaluation, G(z) - G(z without the agent).
defaults:
  - schema_difference
  - _self_
