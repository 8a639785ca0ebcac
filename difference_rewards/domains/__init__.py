"""Domains: the worlds agents act in. A new domain adds a module here, a schema in
``configs.py``, a registry entry below and ``conf/domain/<name>.yaml``."""
from ..registry import Registry
from .bar import BarDomain

DOMAINS: Registry = Registry("domain")
DOMAINS.register("bar")(BarDomain)
DOMAINS.register_lazy("rover", "difference_rewards.domains.rover:RoverDomain")


__all__ = ["DOMAINS", "BarDomain"]
