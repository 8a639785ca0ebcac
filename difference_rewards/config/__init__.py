"""Configuration: the root config of a job, composing it with Hydra, and its checks.

``schema`` holds the top-level :class:`Config`, assembled from every axis's schemas
(the options themselves are registered in ``options``); ``tracking`` the schema of
where runs are recorded; ``compose`` Hydra's ConfigStore and composition; ``validate``
the checks before any compute; ``digest`` a job's identity and :func:`check`, which
validates once; ``resources`` where the shipped ``conf/``, ``sweeps/`` and notebooks are.
"""
from ..options import ConfigError, option, options, register, schemas
from .compose import compose, from_yaml, register_configs, to_config
from .digest import Checked, check, config_digest
from .schema import SCALES, Config, trial_seeds
from .validate import available_devices, validate

__all__ = ["Checked", "Config", "ConfigError", "SCALES", "available_devices", "check", "compose", "config_digest",
           "from_yaml", "option", "options", "register", "register_configs", "schemas", "to_config", "trial_seeds",
           "validate"]
