"""A job's identity: the digest of the part of its config that decides its result.

The digest names a job everywhere: its checkpoint file, its lease, the
``config_digest`` tag of its MLflow run (a rerun skips a job whose digest already has
a FINISHED run). It covers domain, reward, learner, approximator, seed, trials,
scale, ...; not where the job is recorded nor how its progress shows.
:func:`check` validates a config and computes its digest once; the result is passed
down as a value.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from omegaconf import DictConfig, OmegaConf

from .compose import to_config
from .schema import Config
from .tracking import store_uri
from .validate import validate

# Top-level keys that do not change a job's result.
NOT_IN_DIGEST = ("tracking", "progress", "labels", "force", "state_dir", "checkpoint_seconds")
# Options added after runs were recorded, with the value that reproduces those runs:
# at that value they stay out of the digest, so an earlier finished run still counts.
ADDED_LATER = {"learner": {"action_noise": 0.0}, "measure": {"selection_at": "final"}, "approximator": {"neighbours": 0},
               "domain": {"coupling": 1}}


def config_digest(cfg: Config) -> str:
    """sha256 of the result-deciding part of a job's config (a typed Config)."""
    container = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    kept = {k: v for k, v in container.items() if k not in NOT_IN_DIGEST}
    # how the learner computes (fused C or eager torch), not what: a finished run
    # counts whichever engine ran it, and a checkpoint continues on either
    if isinstance(kept.get("learner"), dict):
        kept["learner"] = {k: v for k, v in kept["learner"].items() if k != "engine"}
    for group, defaults in ADDED_LATER.items():
        if isinstance(kept.get(group), dict):
            kept[group] = {k: v for k, v in kept[group].items() if k not in defaults or v != defaults[k]}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Checked:
    """A config that passed :func:`validate`, with its digest. Every layer above
    takes one instead of checking the config again; do not change ``cfg`` after."""

    cfg: Config
    digest: str


def check(cfg: DictConfig | Config | Checked) -> Checked:
    """Validate ``cfg`` (a composed DictConfig or a typed Config) and compute its
    digest, once: a :class:`Checked` passes through as it is."""
    if isinstance(cfg, Checked):
        return cfg
    typed = to_config(cfg)
    typed.tracking.uri = store_uri(typed.tracking.uri)  # the store every command finds the same way
    typed = validate(typed)
    return Checked(typed, config_digest(typed))
