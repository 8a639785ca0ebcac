"""Configuration: the typed schemas, the one registry of options, composing and checks.

``schema`` holds the top-level :class:`Config`; ``registry`` the registration of every
option (name, schema, class, capabilities); ``compose`` Hydra's ConfigStore and
composition; ``validate`` the checks before any compute; ``resources`` where the
shipped ``conf/``, ``sweeps/`` and notebooks are.
"""
from .compose import compose, from_yaml, register_configs, to_config
from .errors import ConfigError
from .registry import option, options, register, schemas
from .schema import SCALES, Config, trial_seeds
from .validate import available_devices, validate

__all__ = ["Config", "ConfigError", "SCALES", "available_devices", "compose", "from_yaml", "option", "options",
           "register", "register_configs", "schemas", "to_config", "trial_seeds", "validate"]
