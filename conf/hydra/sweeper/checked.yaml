# The default: Hydra's basic sweeper (the product of each key's values), whose check that
# every job composes costs one composition per distinct set of config-group choices, not
# one per job (hydra_plugins/dr_launchers/sweeper.py).
defaults:
  - basic
  - _self_
_target_: hydra_plugins.dr_launchers.sweeper.Sweeper
