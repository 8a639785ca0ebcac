"""The CCEA's operators, its team bookkeeping, its approximator, its determinism."""
import numpy as np
import pytest
import torch

from difference_rewards import Config, Experiment
from difference_rewards.approximators.configs import MLPApproximatorConfig, NoApproximatorConfig
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.learners.configs import CCEAConfig
from difference_rewards.nets import MLPShape, forward, layers_forward, layers_sgd_step, sgd_step, to_flat, to_layers
from difference_rewards.rewards.configs import (
    ApproxDifferenceRewardConfig,
    DifferenceRewardConfig,
    GlobalRewardConfig,
)


def rover_cfg(reward=None, seed=0, trials=1, generations=3, k=4, **learner):
    needs = reward is None or isinstance(reward, ApproxDifferenceRewardConfig)
    return Config(
        domain=RoverConfig(n_rovers=4, n_pois=5, world_size=10.0, steps=6),
        reward=reward or ApproxDifferenceRewardConfig(),
        learner=CCEAConfig(generations=generations, population_size=k, **learner),
        approximator=MLPApproximatorConfig() if needs else NoApproximatorConfig(),
        seed=seed,
        trials=trials,
        log_every=1,
        progress="off",
    )


def learner_of(cfg):
    return Experiment(cfg).build()[-1]


def test_mutation_touches_exactly_the_configured_number_of_weights():
    learner = learner_of(rover_cfg(mutation_count=7))
    parents = learner.pop
    children = learner.mutate(parents)
    changed = (children != parents).sum(-1)
    assert changed.shape == parents.shape[:-1]
    assert (changed == 7).all()  # N(0,1) noise is never exactly 0 in float32 in practice


def test_selection_keeps_k_distinct_members():
    learner = learner_of(rover_cfg(k=6, epsilon=0.5))
    fitness = torch.randn(1, 4, 12)
    keep = learner.select(fitness)
    assert keep.shape == (1, 4, 6)
    for row in keep.reshape(-1, 6):
        assert len(set(row.tolist())) == 6


def test_greedy_selection_keeps_the_top_k_and_random_selection_does_not_always():
    greedy = learner_of(rover_cfg(k=5, epsilon=0.0))
    fitness = torch.randn(1, 4, 10)
    keep = greedy.select(fitness)
    top = fitness.topk(5, dim=-1).indices
    assert torch.equal(keep.sort(-1).values, top.sort(-1).values)
    rand = learner_of(rover_cfg(k=5, epsilon=1.0))
    kept_top = [torch.equal(rand.select(fitness).sort(-1).values, top.sort(-1).values) for _ in range(20)]
    assert not all(kept_top)


@pytest.mark.parametrize("reward", [GlobalRewardConfig(), DifferenceRewardConfig(), ApproxDifferenceRewardConfig()])
def test_each_member_gets_its_own_teams_fitness(reward):
    learner = learner_of(rover_cfg(reward))
    learner.generation_step()
    last = learner.last
    perm, fitness, team_fitness = last["perm"], last["fitness"], last["team_fitness"]
    R, N, B = perm.shape
    for n in range(N):
        for b in range(B):
            assert fitness[0, n, perm[0, n, b]] == team_fitness[0, b, n]
    if isinstance(reward, GlobalRewardConfig):  # everyone in a team shares its G
        torch.testing.assert_close(team_fitness, last["G_team"].unsqueeze(-1).expand_as(team_fitness))
    assert learner.pop.shape[2] == 4


def test_difference_fitness_sums_to_the_episode_difference():
    """Sum over steps of D_i,t equals the episode's D_i (sum aggregation)."""
    learner = learner_of(rover_cfg(DifferenceRewardConfig()))
    dom = learner.domain
    team = learner.pop[:, :, :2].permute(0, 2, 1, 3)  # two teams
    gens_state = [g.get_state() for g in learner.gens]
    fitness, _, _ = learner.episode(team, train=True)
    for g, st in zip(learner.gens, gens_state):
        g.set_state(st)
    pos, traj = dom.draw_starts(learner.gens, 2), []
    for _ in range(dom.cfg.steps):
        pos = dom.move(pos, learner.act(to_layers(learner.policy, team), dom.observe(pos, learner.pois)))
        traj.append(pos)
    episode_d = dom.episode_difference(torch.stack(traj, 2), learner.pois)
    torch.testing.assert_close(fitness, episode_d, rtol=1e-5, atol=1e-5)


def test_sgd_step_is_backpropagation():
    shape = MLPShape(10, 5, 1)
    g = torch.Generator().manual_seed(0)
    flat = torch.randn(3, 4, shape.n_params, generator=g, dtype=torch.float64)
    x = torch.randn(3, 4, 10, generator=g, dtype=torch.float64)
    y = torch.randn(3, 4, generator=g, dtype=torch.float64)
    ref = flat.clone().requires_grad_(True)
    loss = 0.5 * ((forward(shape, ref, x, out_tanh=False).squeeze(-1) - y) ** 2).sum()
    loss.backward()
    ours = flat.clone()
    sgd_step(shape, ours, x, y, lr=0.1)
    torch.testing.assert_close(ours, flat - 0.1 * ref.grad)
    # shared networks: gradients averaged over the shared dim
    shared = flat[:, 0].clone()
    ref2 = shared.clone().requires_grad_(True)
    pred = forward(shape, ref2.unsqueeze(1), x, out_tanh=False).squeeze(-1)
    (0.5 * ((pred - y) ** 2).sum(0).mean(0).sum()).backward()
    sgd_step(shape, shared, x, y, lr=0.1, reduce_dims=(1,))
    torch.testing.assert_close(shared, flat[:, 0] - 0.1 * ref2.grad)


@pytest.mark.parametrize("scope", ["individual", "population"])
def test_approximator_learns_a_constant_G(scope):
    """Fed a constant G, G_hat converges to it, so D_hat -> 0 at the counterfactual."""
    from difference_rewards.approximators.mlp import MLPApproximator
    from difference_rewards.domains.outcome import StepOutcome
    from difference_rewards.domains.rover import RoverDomain

    dom = RoverDomain(RoverConfig(n_rovers=3))
    approx = MLPApproximator(MLPApproximatorConfig(scope=scope, lr=0.1), dom, 1)
    approx.init([torch.Generator().manual_seed(1)], 3, 2)
    members = torch.tensor([[[0, 1, 0], [1, 0, 1]]])  # [R=1, B=2, N=3]
    approx.gather(members)
    out = StepOutcome(actions=torch.zeros(1, 2, 3, 2), G=torch.full((1, 2), 3.0), states=torch.zeros(1, 2, 3, 8))
    for _ in range(300):
        approx.observe(out)
    torch.testing.assert_close(approx.counterfactual(out), torch.full((1, 2, 3), 3.0), rtol=1e-3, atol=1e-3)
    approx.scatter(members)


def test_successors_start_from_their_parents_networks():
    learner = learner_of(rover_cfg())
    approx = learner.approximator
    before = approx.params.clone()
    approx.extend(torch.arange(4).expand(1, 4, 4))
    assert approx.params.shape[2] == 8
    torch.testing.assert_close(approx.params[:, :, 4:], before)


def test_same_seed_same_run_and_batched_trials_equal_alone():
    a = Experiment(rover_cfg(seed=3, trials=2)).run()
    b = Experiment(rover_cfg(seed=3, trials=2)).run()
    for k in a.curve:
        np.testing.assert_array_equal(a.as_arrays()[k], b.as_arrays()[k])
    alone = Experiment(rover_cfg(seed=4)).run()
    for k in ("G", "G_best_team", "fitness_mean", "D_hat_error"):
        np.testing.assert_allclose(a.as_arrays()[k][:, 1], alone.as_arrays()[k][:, 0], rtol=1e-5)
    other = Experiment(rover_cfg(seed=0)).run()
    assert not np.array_equal(other.as_arrays()["G"], alone.as_arrays()["G"])


def test_champion_checkpoint_layout():
    res = Experiment(rover_cfg(trials=2)).run()
    assert res.state["policy/champion"].shape == (2, 4, MLPShape(8, 16, 2).n_params)
    assert res.spec["n_params"] == MLPShape(8, 16, 2).n_params
    assert res.spec["observation"][0] == "poi_q0" and res.spec["action"] == ["dx", "dy"]


@pytest.mark.parametrize("engine", ["eager", "fused"])
def test_action_noise_perturbs_training_episodes_only(engine):
    """learner.action_noise: the training episodes' actions get N(0, std) added (so
    the same teams score differently), the evaluation episode stays noise-free, and a
    seed repeats exactly, on both engines (test_fused.py checks they agree)."""
    plain = learner_of(rover_cfg(GlobalRewardConfig(), engine=engine))
    noisy = learner_of(rover_cfg(GlobalRewardConfig(), action_noise=0.5, engine=engine))
    assert noisy.engine.startswith(engine)
    noisy.load_full_state(plain.full_state())
    team = plain.pop[:, :, :2].permute(0, 2, 1, 3)  # 2 teams [R, B, N, P]
    state = plain.full_state()
    f_plain, G_plain, _ = plain.episode(team, train=True)
    f_noisy, G_noisy, _ = noisy.episode(team, train=True)
    assert not torch.equal(G_plain, G_noisy)
    plain.load_full_state(state)
    noisy.load_full_state(state)
    torch.testing.assert_close(plain.episode(team, train=False)[1], noisy.episode(team, train=False)[1])
    runs = [Experiment(rover_cfg(GlobalRewardConfig(), action_noise=0.5, engine=engine)).run().curve["G"]
            for _ in range(2)]
    np.testing.assert_array_equal(np.stack(runs[0]), np.stack(runs[1]))


@pytest.mark.parametrize("value", [-0.1, float("inf"), float("nan"), 1e7, 1e300])
def test_action_noise_must_be_finite_and_non_negative(value):
    from difference_rewards.config import ConfigError, validate

    with pytest.raises(ConfigError, match="learner.action_noise"):
        validate(rover_cfg(GlobalRewardConfig(), action_noise=value))


@pytest.mark.parametrize("engine", ["fused", "eager"])
def test_a_state_of_another_config_is_refused_not_read_out_of_bounds(engine):
    """Through the Python API too: 3 rovers' state into a 5-rover learner segfaulted the
    fused kernel, and 2 POIs' into a 6-POI one read past the POI arrays."""
    import dataclasses

    def learner(**domain):
        cfg = rover_cfg(trials=2)
        cfg = dataclasses.replace(cfg, domain=dataclasses.replace(cfg.domain, **domain),
                                  learner=dataclasses.replace(cfg.learner, engine=engine))
        return Experiment(cfg).build()

    (_, a3, _, small), (_, a5, _, big) = learner(n_rovers=3), learner(n_rovers=5)
    with pytest.raises(ValueError, match=r"'policy/\w+' has shape \(2, 3,"):
        big.load_full_state(small.full_state())
    with pytest.raises(ValueError, match="approximator state has shape"):
        a5.load_state_dict({k: v.numpy() for k, v in a3.state_dict().items()})
    (_, _, _, few_pois) = learner(n_pois=2)
    with pytest.raises(ValueError, match="'domain/poi_pos' has shape"):
        big.load_full_state({**big.full_state(), "domain/poi_pos": few_pois.full_state()["domain/poi_pos"]})
    big.load_full_state(big.full_state())  # its own state still loads
    big.generation_step()
