"""Every config option composes and runs; bad configs are refused, naming the field."""
import itertools
import re

import numpy as np
import pytest
from hydra.errors import ConfigCompositionException, HydraException
from omegaconf.errors import OmegaConfBaseException

from conftest import CONF_DIR, compose, dr_train
from difference_rewards import Experiment
from difference_rewards.config import ConfigError, option, schemas, to_config, validate
from difference_rewards.options.registry import AXES

GROUPS = list(AXES)
SCHEMAS = schemas()


def options(group):
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def test_every_option_file_has_a_schema_and_vice_versa():
    for group in GROUPS:
        assert options(group) == sorted(SCHEMAS[group]), group


def domain_for(group, name):
    """A domain the option works with (learners, approximators and some rewards register theirs)."""
    domains = option(group, name).domains if group in ("learner", "approximator", "reward") else ()
    return domains[-1] if domains and domains[-1] != "*" else "bar"


def reward_taking(approximator: str) -> str | None:
    """A reward that takes this approximator's kind of model (private or joint), where
    the default reward does not."""
    model = option("approximator", approximator).model
    if model == option("reward", "approx_difference").model:
        return None
    return next(r for r in options("reward") if option("reward", r).needs_approximator
                and option("reward", r).model == model)


@pytest.mark.parametrize("group", GROUPS + ["scale", "experiment"])
def test_every_option_composes_and_validates(group):
    for option_name in options(group):
        overrides = ([f"{group}={option_name}"] if group == "domain"
                     else [f"domain={domain_for(group, option_name)}", f"{group}={option_name}"])
        if group == "experiment":
            overrides = [f"experiment={option_name}"]
        if option_name == "none":
            overrides.append("reward=global")
        elif group == "approximator" and reward_taking(option_name):
            overrides.append(f"reward={reward_taking(option_name)}")
        typed = validate(to_config(compose(overrides)))
        if group in SCHEMAS:
            assert getattr(typed, group).name == option_name


@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_that_does_not_pin_an_approximator_takes_the_learned_difference(experiment):
    """A pinned setting with ``reward=learned_difference`` gets its domain's joint model
    (bar_paper once pinned the table, which refused the learned difference)."""
    text = (CONF_DIR / "experiment" / f"{experiment}.yaml").read_text()
    if "/approximator" in text:  # a reading of D_hat's own approximator
        pytest.skip(f"{experiment} pins an approximator")
    typed = validate(to_config(compose([f"experiment={experiment}", "reward=learned_difference"])))
    assert typed.approximator.name == f"joint_{typed.domain.name}"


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
        ("learner.epsilon=1e-39", "learner.epsilon"),  # u * n_nights / epsilon overflows float32
        ("learner.alpha=0", "learner.alpha"),
        ("learner.steps=0", "learner.steps"),
        ("approximator.alpha=2", "approximator.alpha"),
        ("approximator.counterfactual=nearest", "approximator.counterfactual"),
        ("approximator.default_action=10", "approximator.default_action"),
        ("approximator=none", "approximator"),
        ("seed=-1", "seed"),
        ("trials=0", "trials"),
        ("device=cuda", "device"),
        ("measure.selection_at=start", "measure.selection_at"),
        ("measure.selection_at=fresh", "measure.selection_at"),
        ("measure.selection_teams=5", "measure.selection_teams"),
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
    import dataclasses

    from difference_rewards.options import registry

    bar = registry.option("domain", "bar")
    monkeypatch.setitem(registry._OPTIONS["domain"], "bar", dataclasses.replace(bar, has_counterfactual=False))
    with pytest.raises(ConfigError, match="analytic counterfactual"):
        validate(to_config(compose(["reward=difference"])))


def test_cli_refuses_bad_config_before_recording_anything(tmp_path):
    proc = dr_train(["domain.n_agents=0"], tmp_path)
    assert proc.returncode == 2
    assert "domain.n_agents: must be > 0" in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()  # refused before the store was touched


ROVER_COMBOS = list(
    itertools.product(
        ["global", "difference", "approx_difference", "fitness_critic"],
        ["individual", "population"],
        ["zero", "actual"],
        ["sum", "max"],
        ["norm", "axis"],
    )
)


@pytest.mark.parametrize("reward,scope,cs,aggregate,clip", ROVER_COMBOS)
def test_every_rover_combination_smoke_runs(reward, scope, cs, aggregate, clip):
    cfg = compose(
        [
            "domain=rover",
            f"reward={reward}",
            "scale=smoke",
            "domain.n_rovers=3",
            "domain.n_pois=4",
            "domain.steps=4",
            "learner.generations=2",
            "learner.population_size=2",
            f"approximator.scope={scope}",
            f"approximator.counterfactual_state={cs}",
            f"domain.aggregate={aggregate}",
            f"domain.move_clip={clip}",
            "domain.radius=4.0",
        ]
    )
    result = Experiment(cfg).run()
    assert result.steps == [1, 2]
    assert ("approx_mse" in result.curve) == (reward in ("approx_difference", "fitness_critic"))
    assert all(np.isfinite(v).all() for v in result.curve["G"])


@pytest.mark.parametrize(
    "overrides,field",
    [
        (["domain=rover", "domain.n_rovers=0"], "domain.n_rovers"),
        (["domain=rover", "domain.n_pois=-1"], "domain.n_pois"),
        (["domain=rover", "domain.world_size=0.5"], "domain.world_size"),
        (["domain=rover", "domain.start_box=30"], "domain.start_box"),
        (["domain=rover", "domain.steps=0"], "domain.steps"),
        (["domain=rover", "learner.population_size=0"], "learner.population_size"),
        (["domain=rover", "learner.generations=0"], "learner.generations"),
        (["domain=rover", "learner.epsilon=-0.1"], "learner.epsilon"),
        (["domain=rover", "learner.mutation_count=500"], "learner.mutation_count"),
        (["domain=rover", "approximator.lr=0"], "approximator.lr"),
        (["domain=rover", "approximator=table"], "approximator"),
        (["domain=rover", "approximator=none"], "approximator"),
        (["domain=rover", "device=cuda:7"], "device"),
        (["approximator=mlp"], "approximator"),
    ],
)
def test_bad_rover_values_are_refused_naming_the_field(overrides, field):
    with pytest.raises(ConfigError) as err:
        validate(to_config(compose(overrides)))
    assert err.value.field == field


def test_a_learner_from_another_domain_is_refused_naming_it():
    with pytest.raises((ConfigError, HydraException, OmegaConfBaseException)) as err:
        validate(to_config(compose(["learner=ccea"])))
    assert "learner" in str(err.value)


@pytest.mark.parametrize(
    "uri,needle",
    [
        ("sqlite:////nonexistent-folder/x/mlflow.db", "does not exist"),
        ("http://127.0.0.1:9/", "no answer"),
    ],
)
def test_unreachable_tracking_store_fails_fast(tmp_path, uri, needle):
    proc = dr_train([f"tracking.uri={uri}"], tmp_path)
    assert proc.returncode == 2
    assert "tracking store" in proc.stderr and needle in proc.stderr


def test_a_file_that_is_not_a_database_is_refused(tmp_path):
    from difference_rewards.tracking.preflight import TrackingStoreError, check_store

    (tmp_path / "notes.db").write_text("my notes")
    with pytest.raises(TrackingStoreError, match="not a sqlite database"):
        check_store(f"sqlite:///{tmp_path / 'notes.db'}")
    assert (tmp_path / "notes.db").read_text() == "my notes"  # untouched


def test_user_errors_survive_the_trip_from_a_worker_process():
    """joblib workers send a job's exception back pickled: each error rebuilds whole."""
    import pickle

    from difference_rewards.experiment.checkpoints import CheckpointError
    from difference_rewards.tracking.preflight import TrackingStoreError

    for err in (ConfigError("learner.epsilon", "must be in [0, 1], got 2"), CheckpointError("/x.npz", "truncated"),
                TrackingStoreError("sqlite:///x.db", "folder missing")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)


def test_a_whole_number_for_a_true_or_false_setting_is_refused_not_read_as_true():
    for value in ("2", "-1", " 7", "1_0", "'2'"):  # Hydra reads 1_0 as 10; OmegaConf reads the string '2' as true
        with pytest.raises(ConfigError, match=re.escape(f"reward.escalation: takes true or false, got {value!r}")):
            compose(["domain=rover", "reward=dpp", f"reward.escalation={value}"])
    assert compose(["domain=rover", "reward=dpp", "reward.escalation=0"]).reward.escalation is False
    assert compose(["domain=rover", "reward=dpp", "reward.escalation=1"]).reward.escalation is True
    assert compose(["domain=rover", "domain.n_rovers=2"]).domain.n_rovers == 2  # a number setting keeps its numbers
