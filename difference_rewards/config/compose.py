"""Hydra's side of the configs: the ConfigStore, composing, and typed conversion."""
from __future__ import annotations

import difflib
import re
from dataclasses import fields, is_dataclass

from omegaconf import DictConfig, OmegaConf

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra

from ..base.errors import first_line
from ..options import AXES, ConfigError, options, schemas
from .reference import help_text
from .resources import conf_dir
from .schema import Config


SCHEMA_GROUP = "schema"  # schema/<axis>/<name>: outside the axis groups, so not a choice of dr-train


def register_configs() -> None:
    """Store every registered option's schema in Hydra's ConfigStore (``schema/<axis>/<name>``,
    which an option's yaml extends as ``- /schema/<axis>/<name>@_here_``) and the top-level
    ``schema_config``; and the ``dr_help`` resolver of ``dr-train --help``."""
    cs = ConfigStore.instance()
    # Group fields start MISSING so any option's schema (a subclass) can fill them;
    # the Python defaults of Config serve Config() used without Hydra.
    root = OmegaConf.structured(Config)
    for axis in AXES:
        root[axis] = "???"
    cs.store(name="schema_config", node=root)
    for axis, options in schemas().items():
        for name, schema in options.items():
            cs.store(group=f"{SCHEMA_GROUP}/{axis}", name=name, node=schema)
    # Hydra fills its help page with string.Template: a $ of ours must be $$
    OmegaConf.register_new_resolver("dr_help", lambda: help_text().replace("$", "$$"), replace=True)


def to_config(cfg: DictConfig | Config) -> Config:
    """Turn a composed DictConfig into typed dataclasses (a Config passes through)."""
    if isinstance(cfg, Config):
        return cfg
    cfg = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"]) if "hydra" in cfg else cfg
    obj = OmegaConf.to_object(cfg)
    if not isinstance(obj, Config):
        raise ConfigError("<root>", "the composed config does not follow the Config schema")
    return obj


def from_yaml(text: str) -> Config:
    """A typed Config from a run's ``config.yaml`` (each group by its option's schema)."""
    raw = OmegaConf.create(text)
    root = OmegaConf.structured(Config)
    for axis, options in schemas().items():
        name = raw.get(axis, {}).get("name") if axis in raw else None
        if name not in options:
            raise ConfigError(axis, f"config.yaml names option {name!r}; known: {sorted(options)}")
        root[axis] = OmegaConf.structured(options[name])
    return OmegaConf.to_object(OmegaConf.merge(root, raw))


def compose(overrides=(), config_dir=None) -> DictConfig:
    """Compose ``conf/config.yaml`` with ``overrides``, as dr-train would, running
    nothing; ``config_dir``: a user's folder searched before the shipped one."""
    register_configs()
    GlobalHydra.instance().clear()
    overrides = list(overrides)
    if config_dir is not None:
        overrides.append(f"hydra.searchpath=[file://{config_dir}]")
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=overrides)
    strict_bools(overrides, cfg)
    return cfg


def _whole(value: str) -> int | None:
    """The whole number an override's value reads as (Hydra's ``1_0``, a quoted ``'2'``), or None."""
    v = value.strip()
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
        v = v[1:-1].strip()
    try:
        return int(v)
    except ValueError:
        return None


def strict_bools(overrides, cfg: DictConfig) -> None:
    """Refuse ``key=2`` for a true/false setting: OmegaConf reads any whole number as a
    bool (2, -1: true) and says nothing. 0 and 1 stay false and true."""
    for line in overrides:
        key, sep, value = str(line).partition("=")
        key = key.lstrip("+~")
        if not sep or key.startswith("hydra.") or _whole(value) in (None, 0, 1):
            continue
        if isinstance(OmegaConf.select(cfg, key, default=None, throw_on_missing=False), bool):
            raise ConfigError(key, f"takes true or false, got {value!r}")


# what a typed field takes, for the one line of a value of the wrong type
TYPE_WORDS = {"Float": "a number (e.g. 0.05)", "Integer": "a whole number (e.g. 10)",
              "Boolean": "true or false"}


def composition_error(e: BaseException) -> str:
    """One line for Hydra's composition errors: the override and, for a misspelt
    key, the nearest setting; for an unknown option, the options there are."""
    text = str(e)
    cause = e.__cause__ or e.__context__  # Hydra chains some of its reasons implicitly
    mismatch = _option_mismatch(text, cause)
    if mismatch:
        return mismatch
    key = getattr(cause, "full_key", None)
    kind = getattr(cause, "object_type", None)
    if text.startswith("Could not override") and key:
        parent, _, name = key.rpartition(".")
        names = sorted(f.name for f in fields(kind)) if kind is not None and is_dataclass(kind) else []
        close = difflib.get_close_matches(name, names, 1)
        where = parent or "the config"
        return f"invalid override: {key}: no such setting in {where}" + (f"; did you mean {parent + '.' if parent else ''}{close[0]}?" if close else "")
    wrong = re.match(r"Error merging override ([^=\s]+)=(.*)", text)
    kind = re.search(r"could not be converted to (\w+)|is not a valid (bool)", str(cause) if cause is not None else "")
    if wrong and kind:
        typ = kind.group(1) or "Boolean"
        wanted = TYPE_WORDS.get(typ, f"a value of type {typ}")
        return f"invalid override: {wrong.group(1)} takes {wanted}, got {wrong.group(2)!r}"
    found = re.match(r"In '[^']*': Could not find '([^']+)'", text)
    if found:
        options = [o.strip() for o in re.findall(r"^\t(\S+)$", text, flags=re.M)]
        return f"invalid override: no config {found.group(1)!r}" + (f"; available: {', '.join(options)}" if options else "")
    because = f": {first_line(cause)}" if cause is not None and first_line(cause) else ""
    return f"invalid override: {first_line(e)}{because}"


def _option_mismatch(text: str, cause) -> str:
    """For a domain's preset that sets a key the chosen learner or approximator lacks
    (``domain=rover learner=value_table``): which option does not serve the domain,
    and which do."""
    preset = re.match(r"In 'preset/([A-Za-z0-9]+)_[A-Za-z0-9]+'", text)
    kind = getattr(cause, "object_type", None)
    if not preset or kind is None:
        return ""
    domain = preset.group(1)
    for axis in ("learner", "approximator"):
        for name, opt in options(axis).items():
            if opt.schema is kind and not opt.serves(domain):
                fits = [n for n, o in options(axis).items() if o.serves(domain)]
                return (f"invalid override: {axis}={name} does not serve domain={domain}; "
                        f"use {' or '.join(f'{axis}={n}' for n in fits) or f'no {axis} registered serves it'}")
    return ""
