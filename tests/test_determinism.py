"""A seed fully determines a trial; seeds are independent; batching changes nothing."""
import numpy as np

from difference_rewards import Config, Experiment
from difference_rewards.domains.configs import BarConfig
from difference_rewards.learners.configs import ValueTableConfig


def run(seed, trials=1, **learner):
    cfg = Config(
        domain=BarConfig(n_agents=200, n_nights=5, capacity=4.0),
        learner=ValueTableConfig(steps=400, **learner),
        seed=seed,
        trials=trials,
        log_every=50,
        progress="off",
    )
    return Experiment(cfg).run()


def test_same_seed_same_metrics_and_state():
    a, b = run(3), run(3)
    for k in a.curve:
        np.testing.assert_array_equal(a.as_arrays()[k], b.as_arrays()[k])
    for k in a.state:
        np.testing.assert_array_equal(a.state[k], b.state[k])


def test_different_seeds_differ_and_zero_is_a_seed():
    r0, r1 = run(0), run(1)
    assert r0.seeds == [0]
    assert not np.array_equal(r0.as_arrays()["G"], r1.as_arrays()["G"])


def test_batched_trials_equal_trials_run_alone():
    batched = run(5, trials=3)
    assert batched.seeds == [5, 6, 7]
    for j, seed in enumerate(batched.seeds):
        alone = run(seed)
        for k in alone.curve:
            np.testing.assert_array_equal(batched.as_arrays()[k][:, j], alone.as_arrays()[k][:, 0])


def test_softmax_is_deterministic_too():
    a, b = run(2, exploration="softmax"), run(2, exploration="softmax")
    np.testing.assert_array_equal(a.as_arrays()["G"], b.as_arrays()["G"])
