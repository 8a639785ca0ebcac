# D: the analytic difference evaluation, G(z) - G(z without the agent).
defaults:
  - /schema/reward/difference@_here_
  - _self_
