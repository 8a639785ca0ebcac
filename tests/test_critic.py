"""The fitness critic reading (reward=fitness_critic, beyond the paper; issue 17):
an agent's fitness is its critic's estimate along its own trajectory, taken before
the critic is fitted to the episode's mean G_t. These check the eager reference;
tests/test_fused.py checks the kernel against it."""
import numpy as np
import pytest
import torch

from conftest import compose
from difference_rewards import Experiment
from difference_rewards.config import ConfigError, to_config, validate

BASE = ["experiment=rover10_paper", "trials=2", "seed=3", "tracking.enabled=false", "progress=off",
        "learner.population_size=4", "domain.steps=5", "reward=fitness_critic"]


def critic_learner(*over):
    return Experiment(to_config(compose(BASE + list(over)))).build()[3]


@pytest.mark.parametrize("scope", ["population", "individual"])
@pytest.mark.parametrize("aggregate", ["max", "mean"])
def test_fitness_is_the_critics_estimate_along_the_trajectory_then_it_fits_the_episode(scope, aggregate):
    learner = critic_learner(f"approximator.scope={scope}", f"reward.aggregate={aggregate}", "learner.engine=eager")
    approx, reward = learner.approximator, learner.reward
    k = learner.pop.shape[2]
    approx.extend(torch.arange(k).expand(2, learner.domain.n_agents, k))
    members = torch.arange(2 * k).expand(2, learner.domain.n_agents, 2 * k).permute(0, 2, 1)[:, :3]  # 3 teams
    team = torch.cat([learner.pop, learner.pop], dim=2)[:, :, :3].permute(0, 2, 1, 3)
    approx.gather(members)
    seen = {}
    finish = reward.finish

    def spy(G_episode):  # the trajectory and target the critic is about to see
        seen["x"], seen["G"] = list(reward.inputs), G_episode.clone()
        seen["before"] = torch.stack([approx.predict_inputs(x) for x in reward.inputs])
        return finish(G_episode)

    reward.finish = spy
    fitness, G_sum, _ = learner.episode(team, train=True)
    want = seen["before"].amax(0) if aggregate == "max" else seen["before"].mean(0)
    torch.testing.assert_close(fitness, want)
    torch.testing.assert_close(seen["G"], G_sum / learner.domain.cfg.steps)  # the target: the mean G_t
    assert len(seen["x"]) == learner.domain.cfg.steps and reward.inputs == []
    target = seen["G"].unsqueeze(-1)
    after = torch.stack([approx.predict_inputs(x) for x in seen["x"]])
    assert ((after - target) ** 2).mean() < ((seen["before"] - target) ** 2).mean()  # fitted towards it
    assert not torch.equal(fitness, fitness[..., :1].expand_as(fitness))  # agents get their own scores


def test_a_seed_repeats_and_the_run_logs_the_critics_error():
    runs = [Experiment(to_config(compose(BASE + ["learner.generations=3", "log_every=1"]))).run() for _ in range(2)]
    for key in ("G", "approx_mse", "fitness_mean"):
        assert key in runs[0].curve
        np.testing.assert_array_equal(np.stack(runs[0].curve[key]), np.stack(runs[1].curve[key]))


@pytest.mark.parametrize("over,field", [
    (["experiment=bar_paper", "reward=fitness_critic"], "reward"),
    (["experiment=rover10_paper", "reward=fitness_critic", "reward.aggregate=min"], "reward.aggregate"),
    (["experiment=rover10_paper", "reward=fitness_critic", "approximator=none"], "approximator.*approximator=mlp"),
    (["experiment=rover10_paper", "reward=fitness_critic", "learner.engine=fused", "domain.aggregate=max"],
     "learner.engine"),
])
def test_bad_critic_settings_are_refused_before_compute(over, field):
    with pytest.raises(ConfigError, match=field):
        validate(to_config(compose(over)))
