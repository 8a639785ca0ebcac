"""Every config option composes and runs; bad configs are refused, naming the field."""
import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException, HydraException
from omegaconf.errors import OmegaConfBaseException

from conftest import CONF_DIR, compose
from difference_rewards import Experiment
from difference_rewards.config import SCHEMAS, to_config, validate
from difference_rewards.errors import ConfigError

GROUPS = ["domain", "reward", "learner", "approximator", "tracking"]


def options(group):
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def test_every_option_file_has_a_schema_and_vice_versa():
    for group in GROUPS:
        assert options(group) == sorted(SCHEMAS[group]), group


@pytest.mark.parametrize("group", GROUPS + ["scale", "experiment"])
def test_every_option_composes(group):
    for option in options(group):
        cfg = compose([f"{group}={option}"])
        typed = to_config(cfg)
        if group in SCHEMAS:
            assert getattr(typed, group).name == option


def test_scale_presets_set_the_domain_sizes():
    steps = {s: to_config(compose([f"scale={s}"])).learner.steps for s in options("scale")}
    assert steps["smoke"] < steps["quick"] < steps["paper"] == 500_000
    paper = to_config(compose(["experiment=bar_paper"]))
    assert (paper.scale, paper.domain.n_agents, paper.learner.steps) == ("paper", 1000, 500_000)


COMBOS = list(
    itertools.product(
        ["global", "difference", "approx_difference"],
        ["epsilon_greedy", "softmax"],
        ["eq", "algorithm2"],
        ["default", "taken", "expected"],
    )
)


@pytest.mark.parametrize("reward,exploration,ema,cf", COMBOS)
def test_every_combination_smoke_runs(reward, exploration, ema, cf):
    cfg = compose(
        [
            f"reward={reward}",
            "scale=smoke",
            "domain.n_agents=60",
            "learner.steps=40",
            "log_every=20",
            f"learner.exploration={exploration}",
            f"learner.ema={ema}",
            f"approximator.ema={ema}",
            f"approximator.counterfactual={cf}",
        ]
    )
    result = Experiment(cfg).run()
    assert result.steps == [20, 40]
    assert all(v.shape == (1,) for v in result.curve["G"])
    assert ("D_hat_error" in result.curve) == (reward == "approx_difference")


@pytest.mark.parametrize(
    "override,field",
    [
        ("domain.n_agents=0", "domain.n_agents"),
        ("domain.n_agents=-3", "domain.n_agents"),
        ("domain.capacity=0", "domain.capacity"),
        ("domain.capacity=-1.5", "domain.capacity"),
        ("domain.n_nights=1", "domain.n_nights"),
        ("learner.epsilon=1.5", "learner.epsilon"),
        ("learner.alpha=0", "learner.alpha"),
        ("learner.steps=0", "learner.steps"),
        ("approximator.alpha=2", "approximator.alpha"),
        ("approximator.counterfactual=nearest", "approximator.counterfactual"),
        ("approximator.default_action=10", "approximator.default_action"),
        ("approximator=none", "approximator"),
        ("seed=-1", "seed"),
        ("trials=0", "trials"),
        ("device=cuda", "device"),
    ],
)
def test_bad_values_are_refused_naming_the_field(override, field):
    with pytest.raises(ConfigError) as err:
        validate(to_config(compose([override])))
    assert err.value.field == field
    assert field in str(err.value)


@pytest.mark.parametrize(
    "override,needle",
    [
        ("domain.n_agnts=5", "n_agnts"),  # a typo
        ("domain.n_agents=many", "domain.n_agents"),  # a wrong type
        ("learner.epsilon=abc", "learner.epsilon"),
        ("reward=foo", "reward/foo"),  # an unknown option
    ],
)
def test_typos_wrong_types_and_unknown_options_fail_at_composition(override, needle):
    with pytest.raises((ConfigCompositionException, HydraException, OmegaConfBaseException)) as err:
        compose([override])
    assert needle in str(err.value) + str(err.value.__cause__)


def test_reward_the_domain_cannot_supply_is_refused(monkeypatch):
    from difference_rewards.domains.bar import BarDomain

    monkeypatch.setattr(BarDomain, "has_counterfactual", False)
    with pytest.raises(ConfigError, match="analytic counterfactual"):
        validate(to_config(compose(["reward=difference"])))


def test_cli_refuses_bad_config_before_recording_anything(tmp_path):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    proc = subprocess.run(
        [sys.executable, "-m", "difference_rewards", "domain.n_agents=0"],
        cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120,
    )
    assert proc.returncode == 2
    assert "domain.n_agents: must be > 0" in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()  # refused before the store was touched
