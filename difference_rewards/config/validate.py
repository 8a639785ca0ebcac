"""Whole-config checks, before any compute: every value, and the groups' consistency."""
from __future__ import annotations

import difflib
import math
import os
from dataclasses import fields, is_dataclass

from ..options import AXES, ConfigError, checks, option, options
from .schema import SCALES, Config


def validate(cfg: Config) -> Config:
    """Check every value and the groups' consistency; raise ConfigError naming the field."""
    check_fields(cfg, values=False)
    for axis in AXES:
        node = getattr(cfg, axis)
        opt = option(axis, node.name)
        if not isinstance(node, opt.schema):
            raise ConfigError(axis, f"option {node.name!r} must be configured by {opt.schema.__name__}, "
                              f"got {type(node).__name__}")
        node.validate(axis)  # an option's own message first, then the checks every value gets
    check_fields(cfg)
    cfg.measure.validate("measure")
    checks.one_of("scale", cfg.scale, SCALES)
    checks.non_negative("seed", cfg.seed)
    checks.positive("trials", cfg.trials)
    checks.positive("log_every", cfg.log_every)
    checks.non_negative("checkpoint_seconds", cfg.checkpoint_seconds)
    checks.one_of("progress", cfg.progress, ("auto", "on", "off"))
    every = getattr(cfg.learner, "checkpoint_every", 0)
    if every and every % cfg.log_every:
        raise ConfigError(
            "learner.checkpoint_every",
            f"must be a multiple of log_every ({cfg.log_every}) so checkpoints fall on logged steps, got {every}",
        )
    domain = option("domain", cfg.domain.name)
    reward = option("reward", cfg.reward.name)
    learner = option("learner", cfg.learner.name)
    approximator = option("approximator", cfg.approximator.name)
    if reward.needs_counterfactual and not domain.has_counterfactual:
        raise ConfigError(
            "reward",
            f"{reward.name!r} needs an analytic counterfactual, which domain "
            f"{domain.name!r} cannot supply; use reward=approx_difference or global",
        )
    if reward.domains and not reward.serves(domain.name):
        raise ConfigError("reward", f"{reward.name!r} works on domain {list(reward.domains)}, not {domain.name!r}")
    if reward.needs_approximator and approximator.target is None:
        fits = [o.name for o in options("approximator").values()
                if o.target is not None and o.serves(domain.name) and o.model == reward.model]
        raise ConfigError(
            "approximator",
            f"reward {reward.name!r} needs a {reward.model} model; choose one "
            f"(for domain {domain.name!r}: {', '.join(f'approximator={n}' for n in fits) or 'none fits'}), "
            f"not {approximator.name!r}",
        )
    if reward.needs_approximator and approximator.model != reward.model:
        fits = [o.name for o in options("approximator").values()
                if o.target is not None and o.model == reward.model and o.serves(domain.name)]
        raise ConfigError(
            "approximator",
            f"reward {reward.name!r} takes a {reward.model} model, and approximator={approximator.name} is "
            f"{approximator.model}; use {' or '.join(f'approximator={n}' for n in fits) or 'none fits'}",
        )
    if not learner.serves(domain.name):
        raise ConfigError(
            "learner", f"{learner.name!r} does not learn domain {domain.name!r}; it supports {list(learner.domains)}"
        )
    if not approximator.serves(domain.name):
        raise ConfigError(
            "approximator",
            f"{approximator.name!r} does not fit domain {domain.name!r}; it supports {list(approximator.domains)}",
        )
    classes = {}
    for opt in (domain, reward, learner, approximator):  # an option whose class does not import fails here
        if opt.target is not None:
            try:
                classes[opt.axis] = opt.build()
            except Exception as e:
                raise ConfigError(opt.axis, f"option {opt.name!r}: its class {opt.target!r} cannot be loaded "
                                  f"({type(e).__name__}: {e})") from None
    for axis in ("domain", "learner"):
        check = getattr(classes.get(axis), "check_config", None)
        if check is not None:
            check(cfg)
    if cfg.measure.selection_teams > 0 and not hasattr(classes.get("learner"), "candidates"):
        raise ConfigError("measure.selection_teams", f"the selection measure scores a CCEA's populations; learner "
                          f"{learner.name!r} has none (set measure.selection_teams=0)")
    if cfg.measure.selection_at != "final" and cfg.measure.selection_teams == 0:
        raise ConfigError("measure.selection_at", f"{cfg.measure.selection_at!r} needs the selection measure: "
                          f"set measure.selection_teams > 0 (the merit episodes per candidate)")
    estimate = getattr(classes.get("learner"), "memory_bytes", None)
    if estimate is not None:
        need, have = estimate(cfg), machine_memory()
        if need > have:
            raise ConfigError("memory", f"this setting needs at least {need / 2**30:,.1f} GiB for its arrays "
                              f"(trials x the domain's and learner's sizes); this machine has {have / 2**30:,.1f} GiB")
    available = available_devices(learner.backend)
    if cfg.device not in available:
        raise ConfigError(
            "device",
            f"{cfg.device!r} is not available to learner {learner.name!r} "
            f"({learner.backend} backend) on this machine; available: {available}",
        )
    return cfg


def available_devices(backend: str) -> list[str]:
    """Devices a backend can run on here: numpy is CPU-only; torch adds each CUDA device."""
    if backend == "numpy":
        return ["cpu"]
    import torch  # 2.3 s: only torch-backed learners reach here, and --help never does

    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    return ["cpu"] + (["cuda"] if n else []) + [f"cuda:{i}" for i in range(n)]


MAX_INT = 2**31 - 1  # counts and sizes: more would not finish, or overflows the arrays' indices
FLOAT32_TINY, FLOAT32_MAX = 1.1754943508222875e-38, 3.4028234663852886e38  # float32's smallest normal and largest


def check_fields(obj, path: str = "", values: bool = True) -> None:
    """Every setting known to its schema (``+domain.n_agnets=5`` is refused, not
    ignored) and, with ``values``, every number finite, every whole number within MAX_INT."""
    names = {f.name for f in fields(obj)}
    for key in vars(obj):
        if key not in names and not key.startswith("_"):
            close = difflib.get_close_matches(key, sorted(names), 1)
            hint = f"did you mean {path}{close[0]}?" if close else f"{path.rstrip('.') or 'the config'} has {sorted(names)}"
            raise ConfigError(f"{path}{key}", f"no such setting; {hint}")
    for f in fields(obj):
        value, where = getattr(obj, f.name), f"{path}{f.name}"
        if is_dataclass(value):
            check_fields(value, where + ".", values)
        elif not values or isinstance(value, bool):
            continue
        elif isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(where, f"must be a finite number, got {value}")
        elif isinstance(value, float) and value != 0 and not FLOAT32_TINY <= abs(value) <= FLOAT32_MAX:
            # the engines compute in float32: 1e-300 would be 0 there, 1e300 infinite
            raise ConfigError(where, f"{value:g} does not survive float32, the engines' precision (it would be "
                                     f"{'0' if abs(value) < FLOAT32_TINY else 'inf'}); give a value of magnitude "
                                     f"{FLOAT32_TINY:.3g} to {FLOAT32_MAX:.3g}, or 0")
        elif isinstance(value, int) and abs(value) > MAX_INT:
            raise ConfigError(where, f"{value} is over the bound of {MAX_INT:,}")


def machine_memory() -> int:
    """Physical memory in bytes (the whole machine: a job alone may use most of it)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
