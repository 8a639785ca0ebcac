"""Domains: the worlds agents act in. A new domain is a module here, its schema in
``configs.py``, one ``register`` call below and ``conf/domain/<name>.yaml``."""
from ..options.registry import register
from .configs import BarConfig, RoverConfig

register("domain", "bar", BarConfig, "difference_rewards.domains.bar:BarDomain", has_counterfactual=True)
register("domain", "rover", RoverConfig, "difference_rewards.domains.rover:RoverDomain", has_counterfactual=True)
