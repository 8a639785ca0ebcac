# D++: D, or the gain of counterfactual partners (copies of the rover at its place),
# (G(z + n copies) - G(z)) / n for n = 1..coupling-1, by D++'s escalation (rover domain).
defaults:
  - /schema/reward/dpp@_here_
  - _self_
