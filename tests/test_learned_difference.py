"""The learned difference evaluation (approximators/joint.py): with the true G as its
model it is the analytic D, and with a brute-force recomputation of G without (or
with moved) each agent; its model learns G from the trials' data; a resumed run
continues it exactly; a private approximator is refused for it, as it for D_hat."""
import numpy as np
import pytest

from conftest import dr_train
from difference_rewards.approximators.configs import JointModelConfig
from difference_rewards.approximators.joint import JointModel, counterfactual_differences
from difference_rewards.domains import bar

N, K, C = 60, 5, 4.0


def _true_g(x):
    return bar.global_from_attendance(x, C)


def _outcome(seed, T=3):
    actions = np.random.default_rng(seed).integers(0, K, size=(T, N))
    return bar.BarDomain(N, K, C).evaluate(actions)


def test_with_the_true_g_as_its_model_it_is_the_analytic_difference():
    out = _outcome(0)
    learned = counterfactual_differences(_true_g, out.info, out.actions, remove=True, default=0)
    np.testing.assert_allclose(learned, bar.BarDomain(N, K, C).difference(out), rtol=1e-12)


def test_moving_an_agent_to_the_default_night_is_g_recomputed_with_it_moved():
    out = _outcome(1, T=2)
    learned = counterfactual_differences(_true_g, out.info, out.actions, remove=False, default=2)
    for t in range(2):
        for i in (0, 7, 33):
            moved = out.actions[t].copy()
            moved[i] = 2
            brute = bar.global_reward(out.actions[t], K, C) - bar.global_reward(moved, K, C)
            assert learned[t, i] == pytest.approx(brute, abs=1e-12)


def test_the_model_learns_g_from_the_trials_own_samples():
    domain = bar.BarDomain(N, K, C)
    model = JointModel(JointModelConfig(lr=0.03), domain, n_trials=2)
    rng = np.random.default_rng(3)
    for step in range(2000):  # attendances spread around N / K, as agents that explore make them
        p = rng.dirichlet(np.full(K, 3.0), size=2)
        actions = np.stack([rng.choice(K, size=N, p=q) for q in p])
        model.observe(domain.evaluate(actions))
    assert (model.fit_metrics()["model_r2"] > 0.9).all(), model.fit_metrics()
    learned, analytic = [], []
    for _ in range(20):  # its differences follow D's over attendances like those it learned from
        p = rng.dirichlet(np.full(K, 3.0), size=2)
        out = domain.evaluate(np.stack([rng.choice(K, size=N, p=q) for q in p]))
        learned.append(model.difference(out).ravel())
        analytic.append(domain.difference(out).ravel())
    assert np.corrcoef(np.concatenate(learned), np.concatenate(analytic))[0, 1] > 0.8


def test_its_state_round_trips_so_a_resumed_run_continues_exactly():
    domain = bar.BarDomain(N, K, C)
    a, b = (JointModel(JointModelConfig(), domain, n_trials=2) for _ in range(2))
    for s in range(50):
        a.observe(_outcome(s, T=2))
    b.load_state_dict({k: np.copy(v) for k, v in a.state_dict().items()})
    for s in range(50, 60):
        a.observe(_outcome(s, T=2))
        b.observe(_outcome(s, T=2))
    out = _outcome(99, T=2)
    np.testing.assert_array_equal(a.difference(out), b.difference(out))


@pytest.mark.parametrize("args,needle", [
    (["reward=approx_difference", "approximator=joint_mlp"],
     "reward 'approx_difference' takes a private model, and approximator=joint_mlp is joint; use approximator=table"),
    (["reward=learned_difference", "approximator=table"],
     "reward 'learned_difference' takes a joint model, and approximator=table is private; use approximator=joint_mlp"),
])
def test_a_model_of_the_other_kind_is_refused_naming_the_fit(tmp_path, args, needle):
    proc = dr_train(["scale=smoke", *args], tmp_path)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr[-2000:]
