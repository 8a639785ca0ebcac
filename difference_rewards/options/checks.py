"""Small validators used by every config schema's ``validate`` method.

Each also notes its rule while :func:`recording` is on: the configuration reference
and ``dr-train --help`` read the allowed ranges from the checks themselves, so the
docs cannot drift from what is enforced."""
from __future__ import annotations

from contextlib import contextmanager

from .errors import ConfigError

_noted: dict[str, str] | None = None


@contextmanager
def recording():
    """Collect ``{field: rule}`` of every check that runs inside (values still checked)."""
    global _noted
    outer, _noted = _noted, {}
    try:
        yield _noted
    finally:
        _noted = outer


def note(field: str, rule: str) -> None:
    """Record a rule checked outside these helpers (see :func:`recording`)."""
    if _noted is not None:
        _noted.setdefault(field, rule)


def positive(field: str, value) -> None:
    note(field, "> 0")
    if not value > 0:
        raise ConfigError(field, f"must be > 0, got {value!r}")


def non_negative(field: str, value) -> None:
    note(field, ">= 0")
    if not value >= 0:
        raise ConfigError(field, f"must be >= 0, got {value!r}")


def rate(field: str, value) -> None:
    """A learning rate: in (0, 1]."""
    note(field, "in (0, 1]")
    if not 0 < value <= 1:
        raise ConfigError(field, f"must be in (0, 1], got {value!r}")


def probability(field: str, value) -> None:
    note(field, "in [0, 1]")
    if not 0 <= value <= 1:
        raise ConfigError(field, f"must be in [0, 1], got {value!r}")


def one_of(field: str, value, allowed) -> None:
    note(field, "one of " + ", ".join(map(str, allowed)))
    if value not in allowed:
        raise ConfigError(field, f"must be one of {list(allowed)}, got {value!r}")


def at_least(field: str, value, minimum) -> None:
    note(field, f">= {minimum}")
    if not value >= minimum:
        raise ConfigError(field, f"must be >= {minimum}, got {value!r}")
