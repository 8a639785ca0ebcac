# A fitness critic (beyond the paper): fitness = the agent's approximator's estimate of the
# episode's G over its own trajectory (max or mean); the approximator is fitted to each episode's G.
defaults:
  - /schema/reward/fitness_critic@_here_
  - _self_
