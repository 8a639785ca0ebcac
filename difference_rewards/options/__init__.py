"""What an option is: its registration (name, schema, class, capabilities), the
validators its schema uses, and the error a bad value raises.

This layer sits below the axes: each axis package (``domains``, ``rewards``, ...)
registers its options here, and ``config`` assembles the root config from them.
"""
from .errors import ConfigError
from .registry import AXES, Option, math_label, option, options, register, schemas

__all__ = ["AXES", "ConfigError", "Option", "math_label", "option", "options", "register", "schemas"]
