"""A name -> builder registry, the one way components are built from configs."""
from __future__ import annotations

from typing import Callable, Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """Maps an option name (the ``name`` field of its config schema) to its builder."""

    def __init__(self, axis: str):
        self.axis = axis
        self._builders: dict[str, Callable[..., T]] = {}

    def register(self, name: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
        def deco(builder: Callable[..., T]) -> Callable[..., T]:
            if name in self._builders:
                raise ValueError(f"{self.axis} option {name!r} registered twice")
            self._builders[name] = builder
            return builder

        return deco

    def get(self, name: str) -> Callable[..., T]:
        try:
            return self._builders[name]
        except KeyError:
            raise KeyError(
                f"unknown {self.axis} option {name!r}; known: {sorted(self._builders)}"
            ) from None

    def names(self) -> list[str]:
        return sorted(self._builders)
