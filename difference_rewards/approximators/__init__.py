"""Approximators: each agent's private model G_hat_i of the system evaluation. A new
one is a module here, its schema in ``configs.py``, one ``register`` call below (the
domains it fits) and ``conf/approximator/<name>.yaml``."""
from ..options.registry import register
from .configs import (JointModelConfig, MLPApproximatorConfig, NoApproximatorConfig, PooledModelConfig,
                      TableApproximatorConfig)

# `none` builds nothing: rewards that need no approximator (G, D) fit every domain
register("approximator", "none", NoApproximatorConfig, None, domains=("*",))
register("approximator", "table", TableApproximatorConfig, "difference_rewards.approximators.table:TableApproximator",
         domains=("bar",))
register("approximator", "joint_bar", JointModelConfig, "difference_rewards.approximators.joint:JointModel",
         domains=("bar",), model="joint")
register("approximator", "mlp", MLPApproximatorConfig, "difference_rewards.approximators.mlp:MLPApproximator",
         domains=("rover",))
register("approximator", "joint_rover", PooledModelConfig, "difference_rewards.approximators.pooled:PooledModel",
         domains=("rover",), model="joint")
