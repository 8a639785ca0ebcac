"""A name -> builder registry, the one way components are built from configs."""
from __future__ import annotations

import importlib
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

    def register_lazy(self, name: str, target: str) -> None:
        """Register ``"package.module:Name"``, imported on first use (keeps torch out
        of jobs that never build it)."""
        if name in self._builders:
            raise ValueError(f"{self.axis} option {name!r} registered twice")
        self._builders[name] = target  # type: ignore[assignment]

    def get(self, name: str) -> Callable[..., T]:
        try:
            builder = self._builders[name]
        except KeyError:
            raise KeyError(
                f"unknown {self.axis} option {name!r}; known: {sorted(self._builders)}"
            ) from None
        if isinstance(builder, str):
            module, attr = builder.split(":")
            builder = self._builders[name] = getattr(importlib.import_module(module), attr)
        return builder

    def names(self) -> list[str]:
        return sorted(self._builders)
