# No private approximator (for rewards G and D).
defaults:
  - /schema/approximator/none@_here_
  - _self_
