"""Hydra launchers of difference-rewards (Hydra looks for plugins in this namespace)."""
