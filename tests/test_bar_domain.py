"""The bar problem's G and D against obviously-correct loops (paper Eqs. 7-8)."""
import itertools
import math

import numpy as np
import pytest
import torch

from difference_rewards.domains import bar


def brute_G(actions, n_nights, c):
    x = [0] * n_nights
    for a in actions:
        x[a] += 1
    return sum(xk * math.exp(-xk / c) for xk in x)


@pytest.mark.parametrize("shape,K,c", [((40,), 5, 3.0), ((3, 4, 25), 10, 10.0), ((2, 7), 2, 1.5)])
def test_global_and_difference_match_brute_force(shape, K, c):
    rng = np.random.default_rng(0)
    actions = rng.integers(0, K, size=shape)
    G = bar.global_reward(actions, K, c)
    D = bar.difference_rewards(actions, K, c)
    assert G.shape == shape[:-1] and D.shape == shape
    for lead in np.ndindex(*shape[:-1]):
        row = list(actions[lead])
        assert G[lead] == pytest.approx(brute_G(row, K, c), rel=1e-12)
        for i in range(len(row)):
            without_i = row[:i] + row[i + 1 :]  # remove the agent entirely
            expected = brute_G(row, K, c) - brute_G(without_i, K, c)
            assert D[lead + (i,)] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_attendance_counts_each_night():
    actions = np.array([[0, 2, 2, 1, 2], [1, 1, 1, 1, 1]])
    np.testing.assert_array_equal(bar.attendance(actions, 3), [[1, 1, 3], [0, 5, 0]])


def test_torch_tensors_are_accepted():
    a = torch.tensor([[0, 1, 1, 3]])
    np.testing.assert_allclose(bar.global_reward(a, 4, 2.0), bar.global_reward(a.numpy(), 4, 2.0))
    np.testing.assert_allclose(bar.difference_rewards(a, 4, 2.0), bar.difference_rewards(a.numpy(), 4, 2.0))


def test_out_of_range_actions_are_refused():
    with pytest.raises(ValueError, match="night indices"):
        bar.global_reward(np.array([0, 3]), 3, 1.0)


def test_domain_hot_path_equals_pure_functions():
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 10, size=(3, 200))
    dom = bar.BarDomain(200, 10, 4.0)
    out = dom.evaluate(actions)
    np.testing.assert_allclose(out.G, bar.global_reward(actions, 10, 4.0))
    np.testing.assert_allclose(dom.difference(out), bar.difference_rewards(actions, 10, 4.0))


@pytest.mark.parametrize("N,K,c", [(6, 3, 2.0), (8, 2, 1.0), (7, 3, 1.0), (5, 4, 3.0)])
def test_reference_optimum_is_the_true_optimum_on_small_problems(N, K, c):
    best = max(brute_G(a, K, c) for a in itertools.product(range(K), repeat=N))
    assert bar.optimal_global_reward(N, K, c) == pytest.approx(best)


def test_reference_optimum_of_the_paper_setting():
    # 9 nights at capacity, everyone else on the tenth night.
    expected = 9 * 10 * math.exp(-1) + 910 * math.exp(-91)
    assert bar.optimal_global_reward(1000, 10, 10.0) == pytest.approx(expected)
