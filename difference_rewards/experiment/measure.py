"""Measure a job's setting, trained (from its checkpoint state) or fresh.

The statistics and the samplers are the ``measures`` package; this module brings
them a job's config and checkpoint. A new domain adds its sampler to :data:`SAMPLERS`.
"""
from __future__ import annotations

import numpy as np
import torch

from ..base.progress import progress_bar
from ..config import Config, option, trial_seeds
from ..measures.bar import measure_bar
from ..measures.core import Measurement
from ..measures.rover import Approximation, VisitedStates, measure_rover


def _joint_model(cfg: Config, domain, state, seeds):
    """The run's trained joint model (the learned difference's), or None."""
    if not state or option("approximator", cfg.approximator.name).model != "joint":
        return None
    model = option("approximator", cfg.approximator.name).build()(cfg.approximator, domain, len(seeds))
    model.load_state_dict(state)
    return model


def _bar(cfg: Config, domain, state, seeds, n, bar):
    G_hat = state.get("approximator/G_hat") if state else None
    a = cfg.approximator
    return measure_bar(domain, n, seeds, G_hat, getattr(a, "counterfactual", "default"),
                       getattr(a, "default_action", 0), cfg.measure.chunk, progress=bar,
                       model=_joint_model(cfg, domain, state, seeds))


def _rover(cfg: Config, domain, state, seeds, n, bar):
    put = lambda k: torch.as_tensor(state[k], device=domain.device, dtype=domain.dtype)  # noqa: E731
    approx = None
    if state and "approximator/params" in state:
        approx = Approximation(put("approximator/params"), cfg.approximator.hidden,
                               cfg.approximator.counterfactual_state)
    pois, visited = None, None
    if cfg.measure.pois == "trial" or cfg.measure.states == "visited":
        if not state or "domain/poi_pos" not in state:
            raise ValueError(f"measure.pois=trial / states=visited need a trained run's POIs (domain/poi_pos "
                             f"in its checkpoint)")
        pois = tuple(torch.as_tensor(state[k], dtype=torch.float64) for k in ("domain/poi_pos", "domain/poi_val"))
    if cfg.measure.states == "visited":
        if "policy/champion" not in state:
            raise ValueError("measure.states=visited needs the run's champion team (policy/champion)")
        visited = VisitedStates(domain, torch.as_tensor(state["policy/champion"]), pois, cfg.learner.hidden)
    return measure_rover(domain, n, seeds, approx, pois, cfg.measure.chunk, progress=bar, visited=visited,
                         model=_joint_model(cfg, domain, state, seeds))


SAMPLERS = {"bar": _bar, "rover": _rover}


def measure(cfg: Config, state: dict[str, np.ndarray] | None, samples: int | None = None,
            in_worker: bool = False) -> Measurement:
    """Factoredness and learnability of ``cfg``'s rewards, per trial.

    ``state``: the arrays of a checkpoint (trained approximators, POIs), or the
    fresh components' state; ``samples`` overrides ``cfg.measure.samples``.
    """
    n = samples if samples is not None else cfg.measure.samples
    seeds = trial_seeds(cfg, cfg.measure.seed)  # the job's trial layout, on the sampling seed
    for key in ("approximator/params", "approximator/G_hat", "approximator/W1", "domain/poi_pos"):
        if state and key in state and len(state[key]) != len(seeds):
            raise ValueError(f"checkpoint array {key} holds {len(state[key])} trials, the config {len(seeds)}")
    domain = option("domain", cfg.domain.name).build().from_config(cfg.domain, device=cfg.device)
    with progress_bar(n, "sampling", cfg.progress, in_worker) as bar:
        tally = SAMPLERS[cfg.domain.name](cfg, domain, state, seeds, n, bar)
    return tally.result(cfg.measure.reading, prefix="visited/" if cfg.measure.states == "visited" else "")
