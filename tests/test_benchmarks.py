"""The benchmarks run what the figures run: every reward of a figure's sweep spec, in
its pinned setting (a plugin reward, such as the domain-bound fitness critic, must not
enter a figure's projection). No timing is asserted here."""
import math
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import bench_bar  # noqa: E402
import bench_coupling  # noqa: E402
import bench_rover  # noqa: E402
import learned_difference_cost  # noqa: E402
from difference_rewards.commands.sweep import load_spec  # noqa: E402
from difference_rewards.config import compose, to_config  # noqa: E402
from difference_rewards.config.validate import validate  # noqa: E402


def test_the_projections_count_the_figures_rewards_and_trials():
    assert bench_bar.rewards() == load_spec("figure2")["rewards"]
    assert bench_bar.PAPER_TRIALS == load_spec("figure2")["paper_trials"]
    assert bench_rover.rewards() == load_spec("figure3")["rewards"] == load_spec("figure4")["rewards"]
    assert "fitness_critic" not in bench_rover.rewards()


@pytest.mark.parametrize("reward", bench_bar.rewards())
def test_bar_benchmark_runs_each_figure2_reward(reward):
    rate = bench_bar.rate(reward, trials=1, steps=20)
    assert math.isfinite(rate) and rate > 0


@pytest.mark.parametrize("n_rovers", [10, 100])
def test_rover_benchmark_settings_validate_for_each_reward(n_rovers):
    for reward in bench_rover.rewards():
        cfg = validate(bench_rover.build(n_rovers, reward, 2, 3, "cpu", "auto"))
        assert cfg.reward.name == reward and cfg.domain.n_rovers == n_rovers


def test_every_rover_benchmark_cell_times_the_same_trial_generations():
    for gens, batches in ((300, (1, 10, 3)), (50, (1, 10))):
        work = {bench_rover.agent_steps(bench_rover.build(10, "global", t, bench_rover.per_batch(gens, t), "cpu"))
                for t in batches}
        assert len(work) == 1, work
    assert bench_rover.per_batch(50, 150) == 2  # a floor of 2 generations per run


@pytest.mark.parametrize("setting", sorted(learned_difference_cost.SETTINGS))
def test_the_learned_difference_cost_cells_are_the_settings_they_name(setting):
    over, _, _ = learned_difference_cost.SETTINGS[setting]
    for label, extra in learned_difference_cost.cells(setting):
        cfg = validate(to_config(compose(over + extra)))
        assert cfg.reward.name == ("learned_difference" if label.startswith("learned") else "difference")
        assert getattr(cfg.approximator, "neighbours", 0) == learned_difference_cost.NEIGHBOURS.get(setting, 0) * (
            "neighbours" in label)
        assert (cfg.learner.engine == "eager") == (label == "D eager") or cfg.domain.name == "bar"


def test_the_coupling_benchmark_times_each_reward_at_coupling_one_and_three():
    seconds, engine = bench_coupling.timed(["experiment=rover10_coupled", "trials=1", "reward=dpp",
                                            "domain.coupling=3", "domain.n_rovers=4", "learner.population_size=2"], 1, 2)
    assert seconds > 0 and engine == "eager" and bench_coupling.REWARDS == ("global", "difference", "dpp")
    # D++ at coupling 1 has no partner to add: it is D, on the fused kernel
    assert bench_coupling.timed(["experiment=rover10_coupled", "trials=1", "reward=dpp", "domain.coupling=1",
                                 "domain.n_rovers=4", "learner.population_size=2"], 1, 1)[1] == "fused"
