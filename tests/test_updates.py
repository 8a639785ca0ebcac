"""Eqs. 4, 5 and 6 on hand-worked examples."""
import math

import numpy as np
import pytest

from difference_rewards import Config, Experiment
from difference_rewards.approximators.configs import TableApproximatorConfig
from difference_rewards.domains.configs import BarConfig
from difference_rewards.learners.configs import ValueTableConfig
from difference_rewards.ema import ema
from difference_rewards.rewards.configs import (
    ApproxDifferenceRewardConfig,
    DifferenceRewardConfig,
    GlobalRewardConfig,
)


def test_ema_forms():
    assert ema(2.0, 10.0, 0.1, "eq") == pytest.approx(2.8)  # (1-a) x + a y
    assert ema(2.0, 10.0, 0.1, "algorithm2") == pytest.approx(9.2)  # a x + (1-a) y
    with pytest.raises(ValueError):
        ema(1.0, 1.0, 0.1, "other")


def one_step(reward, **approx):
    """Two agents, two nights, c = 1, greedy with zero tables: both take night 0."""
    cfg = Config(
        domain=BarConfig(n_agents=2, n_nights=2, capacity=1.0),
        reward=reward,
        learner=ValueTableConfig(steps=1, epsilon=0.0, tie_break=0.0),
        approximator=TableApproximatorConfig(**approx),
        progress="off",
    )
    return Experiment(cfg).run().state


G1 = 2 * math.exp(-2)  # attendance (2, 0)


def test_eq4_eq5_eq6_default_action():
    s = one_step(ApproxDifferenceRewardConfig(), default_action=0)
    # Eq. 4: G_hat(0) <- 0.9 * 0 + 0.1 * G
    np.testing.assert_allclose(s["approximator/G_hat"][0], [[0.1 * G1, 0], [0.1 * G1, 0]], rtol=1e-6)
    # Eq. 5: D_hat = G - G_hat(c=0) = 0.9 G; Eq. 6: V(0) <- 0.1 * D_hat
    np.testing.assert_allclose(s["learner/V"][0], [[0.1 * 0.9 * G1, 0], [0.1 * 0.9 * G1, 0]], rtol=1e-6)


def test_eq5_with_another_default_action():
    s = one_step(ApproxDifferenceRewardConfig(), default_action=1)
    # G_hat(1) is still 0, so D_hat = G and V(0) = 0.1 G
    np.testing.assert_allclose(s["learner/V"][0, :, 0], [0.1 * G1] * 2, rtol=1e-6)


def test_algorithm2_literal_form():
    s = one_step(ApproxDifferenceRewardConfig(), ema="algorithm2", counterfactual="taken")
    g_hat = 0.9 * G1  # 0.1 * 0 + 0.9 * G
    np.testing.assert_allclose(s["approximator/G_hat"][0, :, 0], [g_hat] * 2, rtol=1e-6)
    d_hat = G1 - g_hat  # the entry of the action taken
    # the learner keeps Eq. 6 here (its own ema option is separate)
    np.testing.assert_allclose(s["learner/V"][0, :, 0], [0.1 * d_hat] * 2, rtol=1e-6)


def test_difference_and_global_rewards_update_the_taken_entry():
    d = 2 * math.exp(-2) - math.exp(-1)  # f(2) - f(1)
    s = one_step(DifferenceRewardConfig())
    np.testing.assert_allclose(s["learner/V"][0], [[0.1 * d, 0], [0.1 * d, 0]], rtol=1e-6)
    s = one_step(GlobalRewardConfig())
    np.testing.assert_allclose(s["learner/V"][0], [[0.1 * G1, 0], [0.1 * G1, 0]], rtol=1e-6)


def test_expected_counterfactual_averages_under_the_policy():
    from difference_rewards.approximators.table import TableApproximator
    from difference_rewards.domains.bar import BarDomain
    from difference_rewards.domains.outcome import StepOutcome

    dom = BarDomain(1, 3, 1.0)
    approx = TableApproximator(TableApproximatorConfig(counterfactual="expected"), dom, 1)
    approx.G_hat[0, 0] = [1.0, 2.0, 4.0]
    probs = np.array([[[0.2, 0.3, 0.5]]], dtype=np.float32)
    out = StepOutcome(actions=np.array([[1]]), G=np.array([0.0]), policy_probs=lambda: probs)
    assert approx.counterfactual(out)[0, 0] == pytest.approx(0.2 + 0.6 + 2.0)
