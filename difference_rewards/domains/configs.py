"""Typed config schemas of the domain options (``conf/domain/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..options import checks
from ..options.errors import ConfigError


@dataclass
class DomainConfig:
    name: str = "?"

    def validate(self, prefix: str = "domain") -> None:  # pragma: no cover - overridden
        pass


@dataclass
class BarConfig(DomainConfig):
    """Multi-night El Farol bar problem (paper Sec. 4.1)."""

    name: str = "bar"
    n_agents: int = 1000
    n_nights: int = 10
    capacity: float = 10.0

    def validate(self, prefix: str = "domain") -> None:
        checks.positive(f"{prefix}.n_agents", self.n_agents)
        checks.positive(f"{prefix}.capacity", self.capacity)
        checks.at_least(f"{prefix}.n_nights", self.n_nights, 2)


@dataclass
class RoverConfig(DomainConfig):
    """Continuous rover domain (paper Sec. 4.2); defaults are the 10-rover setting.

    ``aggregate``: G over an episode, ``sum`` of G_t (Eq. 10) or per-POI ``max`` over t
    (paper-notes row 7). ``move_clip``: ``norm`` clips a move's length to
    ``move_limit``, ``axis`` clips each coordinate (row 8). ``start_box``: rovers
    start uniform in a square of this side at the centre, redrawn per episode
    (row 9). ``radius`` / ``sensor_radius``: observation radius for G and for the
    sensors, ``None`` for none (row 6). ``coupling``: a POI counts only while k
    rovers within ``radius`` observe it, its step value V k / (the sum of their k
    delta) (paper-notes, "Tight coupling"); 1 is the paper's domain.
    """

    name: str = "rover"
    n_rovers: int = 10
    n_pois: int = 10
    world_size: float = 25.0
    steps: int = 25
    delta_min: float = 1.0
    move_limit: float = 1.0
    move_clip: str = "norm"
    start_box: float = 2.0
    poi_value_low: float = 1.0
    poi_value_high: float = 1.0
    aggregate: str = "sum"
    radius: Optional[float] = None
    sensor_radius: Optional[float] = None
    coupling: int = 1

    def validate(self, prefix: str = "domain") -> None:
        checks.note(f"{prefix}.world_size", "> delta_min")
        checks.note(f"{prefix}.start_box", "in (0, world_size]")
        checks.note(f"{prefix}.poi_value_low", "in [0, poi_value_high]")
        for key in ("radius", "sensor_radius"):
            checks.note(f"{prefix}.{key}", "unset (null), or > 0")
        checks.positive(f"{prefix}.n_rovers", self.n_rovers)
        checks.positive(f"{prefix}.n_pois", self.n_pois)
        checks.note(f"{prefix}.coupling", ">= 1 and <= n_rovers")
        checks.at_least(f"{prefix}.coupling", self.coupling, 1)
        if self.coupling > self.n_rovers:
            raise ConfigError(f"{prefix}.coupling", f"needs that many rovers at a POI at once: at most n_rovers "
                              f"({self.n_rovers}), got {self.coupling}")
        checks.positive(f"{prefix}.world_size", self.world_size)
        checks.positive(f"{prefix}.steps", self.steps)
        checks.positive(f"{prefix}.delta_min", self.delta_min)
        checks.positive(f"{prefix}.move_limit", self.move_limit)
        checks.positive(f"{prefix}.start_box", self.start_box)
        checks.one_of(f"{prefix}.move_clip", self.move_clip, ("norm", "axis"))
        checks.one_of(f"{prefix}.aggregate", self.aggregate, ("sum", "max"))
        if self.world_size <= self.delta_min:
            raise ConfigError(
                f"{prefix}.world_size",
                f"must exceed delta_min ({self.delta_min}) for POIs to be told apart, got {self.world_size}",
            )
        if self.start_box > self.world_size:
            raise ConfigError(f"{prefix}.start_box", f"must fit in the world ({self.world_size}), got {self.start_box}")
        if not 0 <= self.poi_value_low <= self.poi_value_high:
            raise ConfigError(
                f"{prefix}.poi_value_low",
                f"must satisfy 0 <= poi_value_low <= poi_value_high, got {self.poi_value_low}, {self.poi_value_high}",
            )
        for key in ("radius", "sensor_radius"):
            value = getattr(self, key)
            if value is not None:
                checks.positive(f"{prefix}.{key}", value)
