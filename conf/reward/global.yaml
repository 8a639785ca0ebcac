# G: every agent learns from the broadcast system evaluation.
defaults:
  - schema_global
  - _self_
