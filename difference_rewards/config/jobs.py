"""Each job's config of a sweep, composed in the parent at the cost of one composition
per distinct set of config-group choices.

Hydra's basic sweeper composes every job in full before the first starts (about 0.15 s
each with these configs: 12 minutes for a 5000-seed sweep). A job's config is the
composition its config groups pick (``domain=rover``) with its other overrides
(``seed=7``) then set on it one by one, in order; so jobs that pick the same groups
differ only in those, and setting them, as Hydra does, on one composition of those
groups gives each job's config. Which overrides pick groups is the config
repository's to say, as in Hydra's own defaults list.
"""
from __future__ import annotations

from collections.abc import Sequence

from omegaconf import DictConfig, open_dict

from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override


class JobConfigs:
    """``configs(job)``: the config of the job with these overrides as Hydra's
    ``load_sweep_config`` composes it, less its ``hydra`` node (as the job gets it); it
    is shared, good until the next call. It raises what Hydra raises for a job that
    does not compose (a HydraException)."""

    def __init__(self, loader: ConfigLoaderImpl, master: DictConfig):
        self._loader, self._master = loader, master
        self._parser = OverridesParser.create()
        self._parsed: dict[str, tuple[Override, bool]] = {}  # an override, and whether it sets alone
        self._composed: dict[tuple, tuple[DictConfig, dict[str, str]]] = {}  # and what each key was set to

    def __call__(self, job: Sequence[str]) -> DictConfig:
        for line in job:
            if line not in self._parsed:
                o = self._parser.parse_overrides([line])[0]
                self._parsed[line] = o, self._sets_alone(o)
        simple = [self._parsed[line][0] for line in job if self._parsed[line][1]]
        kind = (tuple(line for line in job if not self._parsed[line][1]), tuple(o.key_or_group for o in simple))
        if kind not in self._composed:
            cfg = self._loader.load_sweep_config(self._master, list(job))  # in full
            with open_dict(cfg):
                del cfg["hydra"]  # the typed schema kept
            self._composed[kind] = cfg, {o.key_or_group: o.input_line for o in simple}
            return cfg
        cfg, now = self._composed[kind]
        changed: list[Override] = []  # the keys set to another value than last time, and what lies under them
        for o in simple:
            key = o.key_or_group
            if now[key] != o.input_line or any(key.startswith(c.key_or_group + ".") for c in changed):
                changed.append(o)
        ConfigLoaderImpl._apply_overrides_to_config(changed, cfg)
        now.update((o.key_or_group, o.input_line) for o in changed)
        return cfg

    def _sets_alone(self, o: Override) -> bool:
        """A plain ``key=value`` (no dict or list to merge) on a key that is not a config
        group: Hydra sets it on the composition, which it does not change."""
        if o.is_add() or o.is_force_add() or o.is_delete() or o.package is not None:
            return False
        if o.is_hydra_override() or isinstance(o.value(), (dict, list)):
            return False
        return not self._loader.repository.group_exists(o.key_or_group)


_checked: list[tuple] = []  # the last jobs found to compose: the sweeper's batch, checked before the store


def check_jobs_compose(loader: ConfigLoaderImpl, master: DictConfig, jobs: Sequence[Sequence[str]]) -> None:
    """Raise what Hydra raises for the first of ``jobs`` that does not compose; the same
    jobs found to compose before (by the sweep's callback) are not checked again."""
    key = (id(loader), tuple(map(tuple, jobs)))
    if key in _checked:
        return
    configs = JobConfigs(loader, master)
    for job in jobs:
        configs(job)
    _checked[:] = [key]
