# G: every agent learns from the broadcast system evaluation.
defaults:
  - /schema/reward/global@_here_
  - _self_
