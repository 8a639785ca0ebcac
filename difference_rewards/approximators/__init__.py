"""Approximators: each agent's private model G_hat_i of the system evaluation."""
from ..registry import Registry
from .table import TableApproximator

APPROXIMATORS: Registry = Registry("approximator")
APPROXIMATORS.register("table")(TableApproximator)
APPROXIMATORS.register_lazy("mlp", "difference_rewards.approximators.mlp:MLPApproximator")


@APPROXIMATORS.register("none")
class NoApproximator:
    """Placeholder for rewards that need no approximator; fits every domain."""

    domains = ("bar", "rover")


__all__ = ["APPROXIMATORS", "TableApproximator"]
