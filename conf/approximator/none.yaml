# No private approximator (for rewards G and D).
defaults:
  - schema_none
  - _self_
