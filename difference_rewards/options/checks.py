"""Small validators used by every config schema's ``validate`` method."""
from __future__ import annotations

from .errors import ConfigError


def positive(field: str, value) -> None:
    if not value > 0:
        raise ConfigError(field, f"must be > 0, got {value!r}")


def non_negative(field: str, value) -> None:
    if not value >= 0:
        raise ConfigError(field, f"must be >= 0, got {value!r}")


def rate(field: str, value) -> None:
    """A learning rate: in (0, 1]."""
    if not 0 < value <= 1:
        raise ConfigError(field, f"must be in (0, 1], got {value!r}")


def probability(field: str, value) -> None:
    if not 0 <= value <= 1:
        raise ConfigError(field, f"must be in [0, 1], got {value!r}")


def one_of(field: str, value, allowed) -> None:
    if value not in allowed:
        raise ConfigError(field, f"must be one of {list(allowed)}, got {value!r}")
