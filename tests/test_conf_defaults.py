"""Each default lives in one place: the option's schema. conf/ only selects and pins.

- ``conf/<axis>/<option>.yaml`` holds a defaults list and nothing else;
- composing with no preset budget gives exactly the schemas' defaults;
- a preset or pinned experiment never repeats a value the schema already has;
- the options ``conf/config.yaml`` picks are the ones ``Config()`` starts with.
"""
import dataclasses

import pytest
import yaml

from conftest import CONF_DIR, compose
from difference_rewards import Config
from difference_rewards.config import options, to_config
from difference_rewards.options.registry import AXES


def option_files():
    return [(axis, name) for axis in AXES for name in options(axis)]


@pytest.mark.parametrize("axis,name", option_files())
def test_option_files_hold_no_values(axis, name):
    path = CONF_DIR / axis / f"{name}.yaml"
    assert path.exists(), f"{axis} option {name!r} is registered but {path} is missing"
    raw = yaml.safe_load(path.read_text()) or {}
    values = sorted(set(raw) - {"defaults"})
    assert not values, (f"{path} sets {values}: an option's defaults live in its schema "
                        f"({options(axis)[name].schema.__name__}); pin other values in conf/experiment/")
    assert f"/schema/{axis}/{name}@_here_" in raw.get("defaults", [])


def domain_defaults(domain: str) -> Config:
    """Config() with ``domain``'s schema and the learner/approximator its yaml picks."""
    composed = to_config(compose([f"domain={domain}"]))
    return Config(domain=options("domain")[domain].schema(),
                  learner=options("learner")[composed.learner.name].schema(),
                  approximator=options("approximator")[composed.approximator.name].schema())


def test_python_defaults_pick_the_same_options_as_config_yaml():
    composed, plain = to_config(compose([])), Config()
    for axis in AXES:
        assert getattr(composed, axis).name == getattr(plain, axis).name, axis


@pytest.mark.parametrize("domain", ["bar", "rover"])
def test_paper_scale_composes_exactly_the_schema_defaults(domain):
    got = to_config(compose([f"domain={domain}", "scale=paper"]))
    want = dataclasses.replace(domain_defaults(domain), scale="paper")
    if domain == "rover":  # the rover preset's one budget value: a point every 10 generations
        want.log_every = 10
    assert got == want


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _pinned_files():
    return sorted((CONF_DIR / "preset").glob("*.yaml")) + sorted((CONF_DIR / "experiment").glob("*.yaml"))


@pytest.mark.parametrize("path", _pinned_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_presets_and_experiments_do_not_repeat_defaults(path):
    raw = yaml.safe_load(path.read_text()) or {}
    domain = path.stem.split("_")[0] if path.parent.name == "preset" else "bar"
    for entry in raw.get("defaults", []):
        if isinstance(entry, dict) and "override /domain" in entry:
            domain = entry["override /domain"]
    base = dataclasses.asdict(domain_defaults(domain))
    for key, value in _leaves({k: v for k, v in raw.items() if k != "defaults"}):
        node = base
        for part in key.split("."):
            node = node.get(part, {}) if isinstance(node, dict) else {}
        assert node != value, f"{path.name} sets {key}: {value!r}, which is already its schema default"
