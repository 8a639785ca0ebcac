"""Learning behaviour that the paper's bar result rests on."""
import numpy as np
import pytest

from difference_rewards import Config, Experiment
from difference_rewards.domains.bar import optimal_global_reward
from difference_rewards.domains.configs import BarConfig
from difference_rewards.learners.configs import ValueTableConfig
from difference_rewards.learners.value_table import ValueTableLearner
from difference_rewards.rewards.configs import DifferenceRewardConfig, GlobalRewardConfig


def final_greedy(reward, seed=0):
    cfg = Config(
        domain=BarConfig(n_agents=100, n_nights=5, capacity=4.0),
        reward=reward,
        learner=ValueTableConfig(steps=3000),
        seed=seed,
        trials=4,
        log_every=500,
        progress="off",
    )
    return Experiment(cfg).run().final("G_greedy")


def test_difference_reward_beats_global_reward():
    opt = optimal_global_reward(100, 5, 4.0)
    d = final_greedy(DifferenceRewardConfig())
    g = final_greedy(GlobalRewardConfig())
    assert (d > 0.9 * opt).all(), (d, opt)
    assert d.mean() > 2 * g.mean(), (d, g)


def test_epsilon_greedy_explores_at_the_configured_rate():
    from difference_rewards.domains.bar import BarDomain
    from difference_rewards.rewards.evaluations import GlobalReward

    dom = BarDomain(20000, 10, 10.0)
    learner = ValueTableLearner(ValueTableConfig(epsilon=0.2), dom, GlobalReward(None, dom), [0])
    V = np.zeros_like(learner.V)
    V[..., 3] = 1.0  # make night 3 greedy for everyone
    learner.load_values(V)
    u = learner.rngs[0].random((1, 20000), dtype=np.float32)
    actions, greedy = learner.act(u)
    assert (greedy == 3).all()
    off_greedy = (actions != 3).mean()
    assert off_greedy == pytest.approx(0.2 * 9 / 10, abs=0.01)
    counts = np.bincount(actions[actions != 3], minlength=10)
    assert counts[3] == 0 and (counts[[0, 1, 2, 4, 5, 6, 7, 8, 9]] > 300).all()
    probs = learner.policy_probs(greedy)
    np.testing.assert_allclose(probs.sum(-1), 1.0, rtol=1e-6)
    assert probs[0, 0, 3] == pytest.approx(0.8 + 0.02)


def test_greedy_cache_equals_argmax_after_training():
    from difference_rewards.domains.bar import BarDomain
    from difference_rewards.rewards.evaluations import DifferenceReward

    dom = BarDomain(300, 7, 5.0)
    learner = ValueTableLearner(ValueTableConfig(tie_break=0.0), dom, DifferenceReward(None, dom), [0, 1])
    for _ in range(300):
        learner.train_step()
    assert (learner.V < 0).any() and (learner.V > 0).any()  # both signs exercised
    np.testing.assert_array_equal(learner.greedy_actions(), learner.V.argmax(axis=-1))
