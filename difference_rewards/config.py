"""The top-level config schema, its registration with Hydra, and whole-config checks.

Every option of every group has a dataclass schema (see ``*/configs.py``), so Hydra
refuses a misspelt key or a wrongly typed value while composing; ``validate`` then
checks ranges and cross-group consistency before any compute starts.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig, OmegaConf

from . import checks
from .approximators.configs import (
    ApproximatorConfig,
    MLPApproximatorConfig,
    NoApproximatorConfig,
    TableApproximatorConfig,
)
from .domains.configs import BarConfig, DomainConfig, RoverConfig
from .errors import ConfigError
from .learners.configs import CCEAConfig, LearnerConfig, ValueTableConfig
from .measures.configs import MeasureConfig
from .rewards.configs import (
    ApproxDifferenceRewardConfig,
    DifferenceRewardConfig,
    GlobalRewardConfig,
    RewardConfig,
)
from .tracking.configs import ServerTrackingConfig, TrackingConfig

SCALES = ("smoke", "quick", "paper")

# group -> {option name -> schema}; the yaml file conf/<group>/<name>.yaml extends it.
SCHEMAS: dict[str, dict[str, type]] = {
    "domain": {"bar": BarConfig, "rover": RoverConfig},
    "reward": {
        "global": GlobalRewardConfig,
        "difference": DifferenceRewardConfig,
        "approx_difference": ApproxDifferenceRewardConfig,
    },
    "learner": {"value_table": ValueTableConfig, "ccea": CCEAConfig},
    "approximator": {
        "none": NoApproximatorConfig,
        "table": TableApproximatorConfig,
        "mlp": MLPApproximatorConfig,
    },
    "tracking": {"sqlite": TrackingConfig, "server": ServerTrackingConfig},
}


@dataclass
class Config:
    """One trial's (or one batch of trials') full setting.

    ``seed``: trial ``j`` of this job (``j < trials``) uses seed ``seed + j``; any
    non-negative integer is a seed, 0 included. ``trials``: statistical trials run
    batched inside this job (a tensor axis), each its own independent stream.
    ``log_every``: steps (or generations) between logged metric points.
    ``force``: a job whose resolved config already has a FINISHED run is skipped
    (so re-running a sweep runs only what is missing); ``force=true`` reruns it.
    """

    domain: DomainConfig = field(default_factory=BarConfig)
    reward: RewardConfig = field(default_factory=ApproxDifferenceRewardConfig)
    learner: LearnerConfig = field(default_factory=ValueTableConfig)
    approximator: ApproximatorConfig = field(default_factory=TableApproximatorConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    # factoredness / learnability after training (measure.samples > 0), dr-factoredness
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    scale: str = "quick"
    seed: int = 0
    trials: int = 1
    device: str = "cpu"
    log_every: int = 1000
    checkpoint: bool = True
    progress: str = "auto"
    # Rerun even when a FINISHED run with the same resolved config exists.
    force: bool = False
    # Where running jobs keep full-state checkpoints (<state_dir>/<config digest>.npz).
    state_dir: str = ".dr-state"
    # Free-form labels a sweep or pinned experiment adds (logged as tags).
    labels: dict[str, Any] = field(default_factory=dict)


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (``schema_<name>`` in each group)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    # Group fields start MISSING so any option's schema (a subclass) can fill them;
    # the Python defaults above serve Config() used without Hydra.
    root = OmegaConf.structured(Config)
    for group in SCHEMAS:
        root[group] = "???"
    cs.store(name="schema_config", node=root)
    for group, options in SCHEMAS.items():
        for name, schema in options.items():
            cs.store(group=group, name=f"schema_{name}", node=schema)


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
    for group, options in SCHEMAS.items():
        name = raw.get(group, {}).get("name") if group in raw else None
        if name not in options:
            raise ConfigError(group, f"config.yaml names option {name!r}; known: {sorted(options)}")
        root[group] = OmegaConf.structured(options[name])
    return OmegaConf.to_object(OmegaConf.merge(root, raw))


def compose(overrides=()) -> DictConfig:
    """Compose ``conf/config.yaml`` with ``overrides``, as dr-train would, running nothing."""
    from pathlib import Path

    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    GlobalHydra.instance().clear()
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


def validate(cfg: Config) -> Config:
    """Check every value and the groups' consistency; raise ConfigError naming the field."""
    from .approximators import APPROXIMATORS
    from .domains import DOMAINS
    from .learners import LEARNERS

    for group in ("domain", "reward", "learner", "approximator", "tracking"):
        node = getattr(cfg, group)
        known = SCHEMAS[group]
        if node.name not in known or not isinstance(node, known[node.name]):
            raise ConfigError(f"{group}", f"unknown option {node.name!r}; known: {sorted(known)}")
        node.validate(group)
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

    domain_cls = DOMAINS.get(cfg.domain.name)
    learner_cls = LEARNERS.get(cfg.learner.name)
    approx_cls = APPROXIMATORS.get(cfg.approximator.name)
    if cfg.reward.needs_counterfactual and not domain_cls.has_counterfactual:
        raise ConfigError(
            "reward",
            f"{cfg.reward.name!r} needs an analytic counterfactual, which domain "
            f"{cfg.domain.name!r} cannot supply; use reward=approx_difference or global",
        )
    if cfg.reward.needs_approximator and cfg.approximator.name == "none":
        raise ConfigError(
            "approximator",
            f"reward {cfg.reward.name!r} needs a private approximator; choose one "
            f"(e.g. approximator=table), not 'none'",
        )
    if cfg.domain.name not in learner_cls.domains:
        raise ConfigError(
            "learner",
            f"{cfg.learner.name!r} does not learn domain {cfg.domain.name!r}; "
            f"it supports {list(learner_cls.domains)}",
        )
    if cfg.approximator.name != "none" and cfg.domain.name not in approx_cls.domains:
        raise ConfigError(
            "approximator",
            f"{cfg.approximator.name!r} does not fit domain {cfg.domain.name!r}; "
            f"it supports {list(approx_cls.domains)}",
        )
    domain_cls.check_config(cfg)
    available = available_devices(learner_cls.backend)
    if cfg.device not in available:
        raise ConfigError(
            "device",
            f"{cfg.device!r} is not available to learner {cfg.learner.name!r} "
            f"({learner_cls.backend} backend) on this machine; available: {available}",
        )
    return cfg


def available_devices(backend: str) -> list[str]:
    """Devices a backend can run on here: numpy is CPU-only; torch adds each CUDA device."""
    if backend == "numpy":
        return ["cpu"]
    import torch

    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    return ["cpu"] + (["cuda"] if n else []) + [f"cuda:{i}" for i in range(n)]
