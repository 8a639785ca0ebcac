"""Typed config schemas of the domain options (``conf/domain/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass

from .. import checks
from ..errors import ConfigError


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
        if self.n_nights < 2:
            raise ConfigError(f"{prefix}.n_nights", f"must be >= 2, got {self.n_nights!r}")
