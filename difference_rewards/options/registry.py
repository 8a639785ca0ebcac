"""The one registration of every option: its name, schema, class and capabilities.

Each axis package registers its options in its ``__init__.py`` (they are all imported
by ``config.schema``, which assembles the root config from them)::

    register("learner", "ccea", CCEAConfig, "difference_rewards.learners.ccea:CCEALearner",
             domains=("rover",), backend="torch")

and everything else reads the registration: Hydra's ConfigStore (``schema/<axis>/<name>``), building the component, validation (which domains a learner or
approximator serves, whether a reward needs an approximator or an analytic
counterfactual, which devices a backend runs on) and the tests that compose and run
every option. An option from outside this package registers the same way, from a
module named by the ``difference_rewards.plugins`` entry point group or by
``$DR_PLUGINS`` (comma-separated module names), imported before Hydra composes.
"""
from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from .errors import ConfigError

AXES = ("domain", "reward", "learner", "approximator", "tracking")
PLUGIN_GROUP = "difference_rewards.plugins"
PLUGIN_ENV = "DR_PLUGINS"


@dataclass(frozen=True)
class Option:
    """One option of one axis.

    ``schema``: its typed config dataclass, whose defaults are the option's defaults
    (``conf/<axis>/<name>.yaml`` only selects it). ``target``: the class that builds
    it, or ``"package.module:Name"`` imported on first use (keeps torch out of jobs
    that never build it); None for options with nothing to build.
    ``label``: its short name in tables and plots (rewards: G, D, D_hat).
    ``domains``: for learners and approximators, the domains served (``"*"``: any);
    for rewards, the domains they work on (empty: every one).
    ``needs_approximator`` / ``needs_counterfactual``: for rewards.
    ``model``: for approximators, what they model: ``private`` (each agent's own G_hat_i
    from its own state and action: D_hat) or ``joint`` (one G_hat over the joint state,
    differenced counterfactually); for rewards that need an approximator, the one they take.
    ``has_counterfactual``: for domains, whether analytic D exists.
    ``backend``: for learners, ``numpy`` (CPU only) or ``torch`` (CPU or CUDA).
    """

    axis: str
    name: str
    schema: type
    target: Any = None
    label: str = ""
    domains: tuple[str, ...] = ()
    needs_approximator: bool = False
    needs_counterfactual: bool = False
    has_counterfactual: bool = False
    model: str = "private"
    backend: str = "numpy"

    def build(self):
        """The option's class (imported now if it was registered by name)."""
        if isinstance(self.target, str):
            module, _, attr = self.target.partition(":")
            return getattr(importlib.import_module(module), attr)
        if self.target is None:
            raise ConfigError(self.axis, f"option {self.name!r} has nothing to build")
        return self.target

    def serves(self, domain: str) -> bool:
        return "*" in self.domains or domain in self.domains


_OPTIONS: dict[str, dict[str, Option]] = {axis: {} for axis in AXES}
_loaded_for: str | None = None  # the $DR_PLUGINS the plugins were loaded for


def register(axis: str, name: str, schema: type, target: Any = None, **capabilities) -> Option:
    """Register option ``name`` of ``axis``; its schema's ``name`` field must say ``name``."""
    if axis not in _OPTIONS:
        raise ValueError(f"unknown axis {axis!r}; axes: {list(AXES)}")
    if name in _OPTIONS[axis]:
        raise ValueError(f"{axis} option {name!r} registered twice")
    schema_name = getattr(schema, "__dataclass_fields__", {}).get("name")
    if schema_name is None or schema_name.default != name:
        raise ValueError(f"{axis} option {name!r}: its schema {schema.__name__} must be a dataclass "
                         f"whose `name` field defaults to {name!r}")
    opt = Option(axis, name, schema, target, label=capabilities.pop("label", name), **capabilities)
    _OPTIONS[axis][name] = opt
    return opt


def ensure_loaded() -> None:
    """Import every plugin module, once (again only if ``$DR_PLUGINS`` changes). The
    built-in options are registered by their packages, which ``difference_rewards``
    imports first (through ``config.schema``)."""
    global _loaded_for
    wanted = os.environ.get(PLUGIN_ENV, "")
    if _loaded_for == wanted:
        return
    modules = [ep.value for ep in entry_points(group=PLUGIN_GROUP)]
    modules += [m.strip() for m in wanted.split(",") if m.strip()]
    for module in modules:
        try:
            importlib.import_module(module.partition(":")[0])
        except Exception as e:  # a plugin's own bug must not become our traceback
            raise ConfigError("plugins", f"cannot import plugin module {module!r}: {type(e).__name__}: {e}") from None
    _loaded_for = wanted


def math_label(label: str) -> str:
    """A label as matplotlib mathtext: G -> $G$, D_hat -> $\\hat{D}$, Dpp -> $D^{++}$; a
    longer name stays text."""
    if len(label) == 3 and label.endswith("pp"):
        return f"${label[0]}^{{++}}$"
    base, hat = (label[:-4], True) if label.endswith("_hat") else (label, False)
    if len(base) != 1:
        return label
    return f"$\\hat{{{base}}}$" if hat else f"${base}$"


def options(axis: str) -> dict[str, Option]:
    """Every registered option of ``axis``, by name."""
    ensure_loaded()
    return dict(_OPTIONS[axis])


def option(axis: str, name: str) -> Option:
    """The registration of ``axis`` option ``name``; ConfigError naming the known ones."""
    known = options(axis)
    if name not in known:
        raise ConfigError(axis, f"unknown option {name!r}; known: {sorted(known)}")
    return known[name]


def schemas() -> dict[str, dict[str, type]]:
    """axis -> option name -> schema, for composing and reading configs."""
    return {axis: {n: o.schema for n, o in options(axis).items()} for axis in AXES}
