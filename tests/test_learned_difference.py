"""The learned difference evaluation (approximators/joint.py for the bar, pooled.py
for the rover): with the true G as its model it is the analytic D, and a brute-force
recomputation of G without (or with moved) each agent; the rover's one-pass
counterfactuals are its model recomputed without each rover; each model learns G
from the trials' data; a resumed run continues it exactly; a private approximator is
refused for it, as a joint model is for D_hat."""
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from conftest import dr_train
from difference_rewards.approximators.configs import JointModelConfig, PooledModelConfig
from difference_rewards.approximators.joint import JointModel, counterfactual_differences as bar_differences
from difference_rewards.approximators.pooled import PooledModel, counterfactual_differences
from difference_rewards.config import check, compose
from difference_rewards.domains import bar, rover
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.domains.rover import RoverDomain
from difference_rewards.measures.bar import measure_bar
from difference_rewards.measures.rover import measure_rover

N, K, C = 60, 5, 4.0


def _true_g(x):
    return bar.global_from_attendance(x, C)


def _outcome(seed, T=3):
    actions = np.random.default_rng(seed).integers(0, K, size=(T, N))
    return bar.BarDomain(N, K, C).evaluate(actions)


def test_with_the_true_g_as_its_model_it_is_the_analytic_difference():
    out = _outcome(0)
    learned = bar_differences(_true_g, out.info, out.actions, remove=True, default=0)
    np.testing.assert_allclose(learned, bar.BarDomain(N, K, C).difference(out), rtol=1e-12)


def test_moving_an_agent_to_the_default_night_is_g_recomputed_with_it_moved():
    out = _outcome(1, T=2)
    learned = bar_differences(_true_g, out.info, out.actions, remove=False, default=2)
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
        model.fit(domain.evaluate(actions))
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
        a.fit(_outcome(s, T=2))
    b.load_state_dict({k: np.copy(v) for k, v in a.state_dict().items()})
    for s in range(50, 60):
        a.fit(_outcome(s, T=2))
        b.fit(_outcome(s, T=2))
    out = _outcome(99, T=2)
    np.testing.assert_array_equal(a.difference(out), b.difference(out))


@pytest.mark.parametrize("args,needle", [
    (["reward=approx_difference", "approximator=joint_bar"],
     "reward 'approx_difference' takes a private model, and approximator=joint_bar is joint; use approximator=table"),
    (["reward=learned_difference", "approximator=table"],
     "reward 'learned_difference' takes a joint model, and approximator=table is private; use approximator=joint_bar"),
    (["reward=learned_difference", "approximator=none"],
     "reward 'learned_difference' needs a joint model; choose one (for domain 'bar': approximator=joint_bar)"),
    (["reward=learned_difference", "learner.engine=fused"],
     "learner.engine=fused cannot run with reward=learned_difference (not in the kernel); use auto or eager"),
])
def test_a_model_of_the_other_kind_is_refused_naming_the_fit(tmp_path, args, needle):
    proc = dr_train(["scale=smoke", *args], tmp_path)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr[-2000:]


# -- the rover's sum-pooled model -------------------------------------------------------
ROVER = RoverConfig(n_rovers=6, n_pois=5, world_size=10.0)


def _rover_outcome(seed, R=2, B=3, cfg=ROVER):
    dom = RoverDomain(cfg, dtype=torch.float64)
    g = torch.Generator().manual_seed(seed)
    pois = (torch.rand(R, cfg.n_pois, 2, generator=g, dtype=torch.float64) * cfg.world_size,
            torch.rand(R, cfg.n_pois, generator=g, dtype=torch.float64) + 0.5)
    pos = torch.rand(R, B, cfg.n_rovers, 2, generator=g, dtype=torch.float64) * cfg.world_size
    return dom, dom.evaluate(pos, pois)


def _without_each(pos):
    """``[R, M, N, 2]`` -> ``[R, M, N, N - 1, 2]``: the positions with each rover dropped."""
    N = pos.shape[-2]
    keep = torch.tensor([[j for j in range(N) if j != i] for i in range(N)])
    return pos[..., keep, :]


def test_rover_with_the_true_g_as_its_model_it_is_the_analytic_difference():
    dom, out = _rover_outcome(0)

    def true_g(pos, pois):  # G_t itself, brute force: recomputed with each rover dropped
        at = lambda p, extra: rover.step_reward(p, pois[0][(slice(None),) + (None,) * extra],  # noqa: E731
                                               pois[1][(slice(None),) + (None,) * extra])
        return at(pos, 1), at(_without_each(pos), 2)

    learned, _ = pooled_differences_of(true_g, out)
    torch.testing.assert_close(learned, dom.difference(out), rtol=1e-12, atol=1e-12)


def pooled_differences_of(values, out):
    return counterfactual_differences(values, out.info[0], out.info[1])


@pytest.mark.parametrize("neighbours", [0, 2])
@pytest.mark.parametrize("counterfactual", ["remove", "default"])
def test_rover_one_pass_counterfactuals_equal_the_model_recomputed_without_each_rover(counterfactual, neighbours):
    dom, out = _rover_outcome(1)
    model = PooledModel(PooledModelConfig(counterfactual=counterfactual, hidden=8, neighbours=neighbours), dom,
                        n_trials=2)
    for s in range(5):  # weights and moments away from their start
        model.fit(_rover_outcome(10 + s)[1])
    pos, pois = out.info[0], out.info[1]
    learned, total = pooled_differences_of(model.values, out)
    R, M, N, _ = pos.shape
    if counterfactual == "remove":  # the same sums over N - 1 rovers (the pooling's 1/N is fixed)
        brute = model.total(model.params, _without_each(pos).reshape(R, M * N, N - 1, 2), pois).reshape(R, M, N)
    else:  # each rover in turn at the world's centre
        moved = pos.unsqueeze(2).repeat(1, 1, N, 1, 1)
        moved[:, :, torch.arange(N), torch.arange(N)] = ROVER.world_size / 2
        brute = model.total(model.params, moved.reshape(R, M * N, N, 2), pois).reshape(R, M, N)
    sd, mean = model.var.sqrt()[:, None, None], model.mean[:, None, None]
    torch.testing.assert_close(learned, total.unsqueeze(-1) - (brute * sd + mean), rtol=1e-10, atol=1e-10)
    if neighbours:  # the replay's kept nearest rovers give the model the fit sees
        near = model.nearest(pos, pois)[1][:, :, :neighbours]
        torch.testing.assert_close(model.total(model.params, pos, pois, near), model.total(model.params, pos, pois))
    i = torch.arange(R * M).reshape(R, M) % N  # the factoredness measure's one rover a sample
    torch.testing.assert_close(model.of_one(pos, i, pois), (total, learned.gather(2, i[..., None])[..., 0]))


def test_rover_model_learns_g_t_and_its_differences_follow_d():
    cfg = RoverConfig(n_rovers=4, n_pois=4, world_size=10.0)
    dom, _ = _rover_outcome(0, cfg=cfg)
    model = PooledModel(PooledModelConfig(), dom, n_trials=2)
    g = torch.Generator().manual_seed(5)
    pois = _rover_outcome(0, cfg=cfg)[1].info[1]

    def sample(B):
        return dom.evaluate(torch.rand(2, B, cfg.n_rovers, 2, generator=g, dtype=torch.float64) * 10.0, pois)

    for _ in range(3000):
        model.fit(sample(16))
    assert (model.fit_metrics()["model_r2"] > 0.8).all(), model.fit_metrics()
    out = sample(200)
    learned, _ = pooled_differences_of(model.values, out)
    assert np.corrcoef(learned.ravel().numpy(), dom.difference(out).ravel().numpy())[0, 1] > 0.7


@pytest.mark.parametrize("neighbours", [0, 2])
def test_rover_model_state_round_trips_so_a_resumed_run_continues_exactly(neighbours):
    dom, _ = _rover_outcome(0)
    a, b = (PooledModel(PooledModelConfig(hidden=8, replay=32, batch=8, neighbours=neighbours), dom, n_trials=2)
            for _ in range(2))
    for s in range(12):
        a.fit(_rover_outcome(s)[1])
    b.load_state_dict({k: v.clone() for k, v in a.state_dict().items()})
    for s in range(12, 20):
        a.reward(_rover_outcome(s)[1])
        b.reward(_rover_outcome(s)[1])
    out = _rover_outcome(99)[1]
    torch.testing.assert_close(pooled_differences_of(a.values, out), pooled_differences_of(b.values, out),
                               rtol=0, atol=0)


def test_rover_learned_difference_runs_from_the_command_line_and_logs_its_fit(tmp_path):
    proc = dr_train(["domain=rover", "reward=learned_difference", "scale=smoke", "approximator.warmup=25",
                     "trials=2", "measure.selection_teams=3", "measure.samples=2000", "measure.pois=trial"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for metric in ("model_r2", "model_mse", "D_hat_error", "D_hat_sign_agreement", "selection/D_learned",
                   "factoredness/D_learned", "learnability/D_learned"):
        assert f"final {metric}" in proc.stdout + proc.stderr, metric
    assert "engine eager (reward LearnedDifferenceReward" in proc.stdout + proc.stderr


def test_bar_factoredness_of_the_learned_difference_with_the_true_g_as_its_model_is_d_s():
    dom = bar.BarDomain(N, K, C)
    true_model = SimpleNamespace(predict=_true_g, cfg=SimpleNamespace(counterfactual="remove", default_action=0))
    m = measure_bar(dom, 20_000, [0, 1], model=true_model, chunk=3_000).result("delta")
    np.testing.assert_allclose(m.factoredness["D_learned"], m.factoredness["D"], rtol=1e-12)
    np.testing.assert_allclose(m.learnability["D_learned"], m.learnability["D"], rtol=1e-9)
    np.testing.assert_allclose(m.factoredness["G_hat"], m.factoredness["G"], rtol=1e-12)


def test_rover_learned_difference_moves_with_its_own_move_as_g_hat_does():
    """Removing rover i removes its move too, so (delta reading) D_learned's change under
    i's move is G_hat's: their factoredness agrees sample for sample."""
    dom, _ = _rover_outcome(0)
    model = PooledModel(PooledModelConfig(hidden=8), dom, n_trials=2)
    for s in range(20):
        model.fit(_rover_outcome(30 + s)[1])
    m = measure_rover(dom, 4_000, [0, 1], model=model).result("delta")
    np.testing.assert_allclose(m.factoredness["D_learned"], m.factoredness["G_hat"], rtol=1e-12)
    assert 0.0 < m.factoredness["D_learned"].mean() < 1.0 and (m.learnability["D_learned"] > 0).all()


@pytest.mark.parametrize("which", ["bar", "rover"])
def test_a_checkpoint_whose_counts_cannot_be_is_refused(which):
    if which == "bar":
        model = JointModel(JointModelConfig(), bar.BarDomain(N, K, C), n_trials=2)
        model.fit(_outcome(0, T=2))
    else:
        model = PooledModel(PooledModelConfig(hidden=4), _rover_outcome(0)[0], n_trials=2)
        model.fit(_rover_outcome(0)[1])
    for counts in ([-5, 0], [3, -1], [1, 7]):
        state = dict(model.state_dict())
        state["approximator/counts"] = np.array(counts)
        with pytest.raises(ValueError, match="approximator/counts says"):
            model.load_state_dict(state)


def test_a_checkpoint_whose_nearest_rovers_are_not_this_models_is_refused_by_name():
    dom, out = _rover_outcome(0)
    model = PooledModel(PooledModelConfig(hidden=4, replay=16, neighbours=2), dom, n_trials=2)
    model.fit(out)
    good = model.state_dict()
    all_pooled = PooledModel(PooledModelConfig(hidden=4, replay=16), dom, n_trials=2).state_dict()
    for state, needle in ((all_pooled, "missing.*neighbours=0, not 2"),
                          ({**good, "approximator/replay_near": good["approximator/replay_near"][:, :, :1]}, "shape"),
                          ({**good, "approximator/replay_near": good["approximator/replay_near"].float()}, "float"),
                          ({**good, "approximator/replay_near": good["approximator/replay_near"] + 6}, "0 to 5"),
                          ({**good, "approximator/replay_near": good["approximator/replay_near"] - 1}, "from -1")):
        with pytest.raises(ValueError, match=needle):
            model.load_state_dict(state)


def test_the_neighbours_option_at_its_default_leaves_the_digests_of_earlier_runs():
    """A finished run, or a checkpoint, of the code before the option still counts."""
    for over, digest in ((["domain=rover"], "6b0156535c8fa693"), (["experiment=rover100_paper"], "1d96b8ff3acc0a1f")):
        assert check(compose(over + ["reward=learned_difference"])).digest == digest
        assert check(compose(over + ["reward=learned_difference", "approximator.neighbours=2"])).digest != digest


def test_the_fit_is_nan_not_a_huge_number_while_g_has_not_varied():
    domain = bar.BarDomain(N, K, C)
    model = JointModel(JointModelConfig(fit_rate=1.0), domain, n_trials=2)  # moments of this step alone
    out = _outcome(0, T=2)
    for _ in range(30):
        model.fit(out)  # the same G every step: its running variance is 0
    assert np.isnan(model.fit_metrics()["model_r2"]).all() and np.isfinite(model.fit_metrics()["model_mse"]).all()


def test_a_warm_up_longer_than_the_run_is_said(tmp_path):
    proc = dr_train(["reward=learned_difference", "scale=smoke", "approximator.warmup=300"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ("warning: approximator.warmup=300 covers all 300 rewarded steps of this run: every agent learns from G"
            in proc.stderr), proc.stderr[-2000:]
