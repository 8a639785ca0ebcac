"""Invariants of D_hat derived from its definition (issue 17), pinned by runs.

Zero counterfactual state, one approximator per population: every member of
population i subtracts the same G_hat_i(0, 0) at each step (the network is shared by
the population's teams and sees only its biases at x = 0), so a member's D_hat
fitness is its G fitness minus a constant of its population. CCEA's selection uses
only each population's ranking and random draws, so from the same state and random
streams D_hat picks exactly G's survivors and champions, generation after generation.
One approximator per individual breaks the invariant: the constant becomes each
lineage's own.
"""
import numpy as np
import torch

from conftest import compose
from difference_rewards import Experiment
from difference_rewards.config import to_config

BASE = ["experiment=rover10_paper", "trials=3", "seed=7", "tracking.enabled=false", "progress=off"]


def lockstep(d_hat_overrides, generations=8):
    """A D_hat learner and a G learner from the D_hat learner's full state."""
    _, _, _, dh = Experiment(to_config(compose(BASE + ["reward=approx_difference", *d_hat_overrides]))).build()
    _, _, _, g = Experiment(to_config(compose(BASE + ["reward=global", "approximator=none"]))).build()
    g.load_full_state(dh.full_state())
    same = []
    for _ in range(generations):
        dh.generation_step()
        g.generation_step()
        same.append(torch.equal(dh.last["keep"], g.last["keep"]) and torch.equal(dh.champion, g.champion))
    return same


def test_zero_state_population_d_hat_selects_exactly_as_g():
    assert all(lockstep(["approximator.scope=population", "approximator.counterfactual_state=zero"]))


def test_exploration_noise_does_not_break_the_zero_state_invariant():
    """Noise on training actions (learner.action_noise) lets G_hat see what actions do,
    but the subtracted G_hat_i(0, 0) is still shared by the whole population."""
    noisy = ["learner.action_noise=0.3", "learner.engine=eager"]
    _, _, _, dh = Experiment(to_config(compose(BASE + ["reward=approx_difference", "approximator.scope=population",
                                                       *noisy]))).build()
    _, _, _, g = Experiment(to_config(compose(BASE + ["reward=global", "approximator=none", *noisy]))).build()
    g.load_full_state(dh.full_state())
    for _ in range(4):
        dh.generation_step()
        g.generation_step()
        assert torch.equal(dh.last["keep"], g.last["keep"]) and torch.equal(dh.champion, g.champion)


def test_zero_state_population_d_hat_fitness_is_g_minus_a_population_constant():
    _, _, _, dh = Experiment(to_config(compose(BASE + ["reward=approx_difference", "approximator.scope=population"]))).build()
    _, _, _, g = Experiment(to_config(compose(BASE + ["reward=global", "approximator=none"]))).build()
    g.load_full_state(dh.full_state())
    dh.generation_step()
    g.generation_step()
    gap = g.last["fitness"] - dh.last["fitness"]  # [R, N, 2k]
    assert gap.abs().min() > 0.1  # D_hat does subtract something
    torch.testing.assert_close(gap, gap[..., :1].expand_as(gap), rtol=0, atol=1e-3)


def test_per_individual_d_hat_does_not_select_as_g():
    assert not all(lockstep(["approximator.scope=individual"]))


def test_spearman_matches_pandas_with_ties():
    import numpy as np
    import pandas as pd

    from difference_rewards.measures.selection import spearman

    g = np.random.default_rng(0)
    x = g.integers(0, 5, (4, 3, 30)).astype(float)  # many ties
    y = x + g.normal(0, 2, x.shape)
    rho = spearman(torch.as_tensor(x), torch.as_tensor(y)).numpy()
    for idx in np.ndindex(x.shape[:-1]):
        ref = pd.Series(x[idx]).rank().corr(pd.Series(y[idx]).rank())
        assert abs(rho[idx] - ref) < 1e-12
    assert spearman(torch.ones(5), torch.arange(5.0)).item() == 0.0  # a constant side


def test_selection_quality_is_measured_and_shows_the_invariant():
    """Logged per trial for G, D and the run's D_hat; zero-state per-population D_hat
    ranks every population exactly as G does, so its selection quality is G's."""
    over = BASE + ["reward=approx_difference", "approximator.scope=population", "learner.generations=3",
                   "log_every=1", "measure.selection_teams=6", "learner.population_size=8"]
    result = Experiment(to_config(compose(over))).run()
    m = result.measured
    assert set(m) == {f"selection/{r}{s}" for r in ("G", "D", "D_hat") for s in ("", "_ci95")}
    assert all(v.shape == (3,) for v in m.values())
    assert ((m["selection/G"] >= -1) & (m["selection/G"] <= 1)).all() and (m["selection/G_ci95"] > 0).all()
    assert (m["selection/D_hat"] == m["selection/G"]).all()
    assert not (m["selection/D"] == m["selection/G"]).all()


def test_fresh_selection_measure_scores_the_initial_populations_and_leaves_training_alone():
    """``measure.selection_at=fresh`` scores the untrained populations (still G's ranking
    for zero-state per-population D_hat) and the run trains exactly as unmeasured."""
    over = BASE + ["reward=approx_difference", "approximator.scope=population", "learner.generations=3",
                   "log_every=1", "learner.population_size=8"]
    plain = Experiment(to_config(compose(over))).run()
    fresh = Experiment(to_config(compose(over + ["measure.selection_teams=6", "measure.selection_at=fresh"]))).run()
    final = Experiment(to_config(compose(over + ["measure.selection_teams=6"]))).run()
    for name in plain.curve:
        assert all(np.array_equal(a, b) for a, b in zip(plain.curve[name], fresh.curve[name])), name
    m, f = fresh.measured, final.measured
    assert (m["selection/D_hat"] == m["selection/G"]).all()
    assert not np.array_equal(m["selection/G"], f["selection/G"])  # other populations than the trained ones
