"""Whole-config checks, before any compute: every value, and the groups' consistency."""
from __future__ import annotations

from . import checks
from .errors import ConfigError
from .registry import AXES, option
from .schema import SCALES, Config


def validate(cfg: Config) -> Config:
    """Check every value and the groups' consistency; raise ConfigError naming the field."""
    for axis in AXES:
        node = getattr(cfg, axis)
        opt = option(axis, node.name)
        if not isinstance(node, opt.schema):
            raise ConfigError(axis, f"option {node.name!r} must be configured by {opt.schema.__name__}, "
                              f"got {type(node).__name__}")
        node.validate(axis)
    cfg.measure.validate("measure")
    checks.one_of("scale", cfg.scale, SCALES)
    checks.non_negative("seed", cfg.seed)
    checks.positive("trials", cfg.trials)
    checks.positive("log_every", cfg.log_every)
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
    if reward.needs_approximator and approximator.target is None:
        raise ConfigError(
            "approximator",
            f"reward {reward.name!r} needs a private approximator; choose one "
            f"(e.g. approximator=table), not {approximator.name!r}",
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
    check = getattr(classes.get("domain"), "check_config", None)
    if check is not None:
        check(cfg)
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
    import torch

    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    return ["cpu"] + (["cuda"] if n else []) + [f"cuda:{i}" for i in range(n)]
