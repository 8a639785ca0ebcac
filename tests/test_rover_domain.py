"""Rover sensors, G_t, G and D against slow, obviously-correct loops (Eqs. 9-12)."""
import math

import numpy as np
import pytest
import torch

from difference_rewards.domains import rover


def ref_delta(a, b, dmin):
    return max((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2, dmin * dmin)


def ref_quadrant(dx, dy):
    if dx == 0 and dy == 0:
        return 0
    angle = math.degrees(math.atan2(dy, dx)) % 360.0
    return min(int(angle // 90), 3)


def ref_sensors(rovers, pois, vals, dmin, radius=None):
    out = np.zeros((len(rovers), 8))
    for i, r in enumerate(rovers):
        for j, p in enumerate(pois):
            if radius is None or math.dist(r, p) <= radius:
                out[i, ref_quadrant(p[0] - r[0], p[1] - r[1])] += vals[j] / ref_delta(p, r, dmin)
        for k, o in enumerate(rovers):
            if k != i and (radius is None or math.dist(r, o) <= radius):
                out[i, 4 + ref_quadrant(o[0] - r[0], o[1] - r[1])] += 1.0 / ref_delta(o, r, dmin)
    return out


def ref_step(rovers, pois, vals, dmin, radius=None):
    total = 0.0
    for j, p in enumerate(pois):
        near = [ref_delta(p, r, dmin) for r in rovers if radius is None or math.dist(r, p) <= radius]
        if near:
            total += vals[j] / min(near)
    return total


def ref_global(traj, pois, vals, dmin, radius=None, aggregate="sum"):
    if aggregate == "sum":
        return sum(ref_step(step, pois, vals, dmin, radius) for step in traj)
    total = 0.0
    for j, p in enumerate(pois):
        best = 0.0
        for step in traj:
            best = max(best, ref_step(step, [p], [vals[j]], dmin, radius))
        total += best
    return total


def scene(seed, n_rovers=6, n_pois=7, size=6.0):
    rng = np.random.default_rng(seed)
    rovers = rng.uniform(0, size, (n_rovers, 2))
    pois = rng.uniform(0, size, (n_pois, 2))
    vals = rng.uniform(0.5, 2.0, n_pois)
    # edge cases: POIs exactly on each quadrant boundary of rover 0, one on a rover,
    # and rovers closer than delta_min to each other and to a POI
    pois[0] = rovers[0] + [2.0, 0.0]
    pois[1] = rovers[0] + [0.0, 2.0]
    pois[2] = rovers[0] + [-2.0, 0.0]
    pois[3] = rovers[0] + [0.0, -2.0]
    pois[4] = rovers[1]
    rovers[2] = rovers[1] + [0.3, -0.2]
    rovers[3] = rovers[0] + [-1.5, 0.0]  # on rover 0's q2 boundary
    return rovers, pois, vals


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("radius", [None, 2.5])
def test_sensors_match_reference(seed, radius):
    rovers, pois, vals = scene(seed)
    got = rover.sensors(rovers, pois, vals, delta_min=1.0, radius=radius)
    np.testing.assert_allclose(got, ref_sensors(rovers, pois, vals, 1.0, radius), rtol=1e-10)


def test_quadrant_boundaries():
    dx = torch.tensor([1.0, 0.0, -1.0, 0.0, 0.0, 1.0, -1.0, -1.0, 1.0])
    dy = torch.tensor([0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 1.0, -1.0, -1.0])
    assert rover.quadrant(dx, dy).tolist() == [0, 1, 2, 3, 0, 0, 1, 2, 3]
    for x, y in zip(dx.tolist(), dy.tolist()):
        assert ref_quadrant(x, y) == rover.quadrant(torch.tensor(x), torch.tensor(y)).item()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("radius", [None, 2.5])
def test_step_reward_and_step_difference_match_reference(seed, radius):
    rovers, pois, vals = scene(seed)
    assert rover.step_reward(rovers, pois, vals, 1.0, radius) == pytest.approx(ref_step(rovers, pois, vals, 1.0, radius))
    d = rover.step_difference(rovers, pois, vals, 1.0, radius)
    for i in range(len(rovers)):
        without = np.delete(rovers, i, axis=0)
        expected = ref_step(rovers, pois, vals, 1.0, radius) - ref_step(without, pois, vals, 1.0, radius)
        assert d[i] == pytest.approx(expected, abs=1e-10)


@pytest.mark.parametrize("aggregate", ["sum", "max"])
@pytest.mark.parametrize("radius", [None, 3.0])
def test_episode_G_and_D_match_brute_force_removal(aggregate, radius):
    rng = np.random.default_rng(7)
    T, N, P = 5, 5, 6
    traj = rng.uniform(0, 8, (2, 3, T, N, 2))  # leading axes: 2 x 3 episodes
    pois = rng.uniform(0, 8, (2, 3, P, 2))
    vals = rng.uniform(0.5, 1.5, (2, 3, P))
    traj[0, 0, :, 1] = traj[0, 0, :, 0] + 0.1  # two rovers closer than delta_min
    G = rover.global_reward(traj, pois, vals, 1.0, radius, aggregate)
    D = rover.difference_rewards(traj, pois, vals, 1.0, radius, aggregate)
    assert G.shape == (2, 3) and D.shape == (2, 3, N)
    for a in range(2):
        for b in range(3):
            g = ref_global(traj[a, b], pois[a, b], vals[a, b], 1.0, radius, aggregate)
            assert G[a, b] == pytest.approx(g, rel=1e-10)
            for i in range(N):
                without = np.delete(traj[a, b], i, axis=1)
                g_wo = ref_global(without, pois[a, b], vals[a, b], 1.0, radius, aggregate)
                assert D[a, b, i] == pytest.approx(g - g_wo, abs=1e-9)


def test_a_lone_rover_gets_all_of_G():
    traj = np.array([[[[1.0, 1.0]]], [[[2.0, 1.0]]]])[:, 0]  # T=2, N=1
    pois, vals = np.array([[3.0, 1.0]]), np.array([1.0])
    np.testing.assert_allclose(rover.difference_rewards(traj, pois, vals), [rover.global_reward(traj, pois, vals)])


def test_torch_in_torch_out_numpy_in_numpy_out():
    rovers, pois, vals = scene(0)
    assert isinstance(rover.sensors(rovers, pois, vals), np.ndarray)
    t = rover.sensors(torch.tensor(rovers), torch.tensor(pois), torch.tensor(vals))
    assert isinstance(t, torch.Tensor) and t.shape == (6, 8)


def test_moves_are_clipped_to_the_limit_and_the_world():
    from difference_rewards.domains.configs import RoverConfig

    dom = rover.RoverDomain(RoverConfig(world_size=10.0))
    pos = torch.tensor([[5.0, 5.0], [9.5, 5.0], [5.0, 5.0]])
    act = torch.tensor([[3.0, 4.0], [1.0, 0.0], [0.3, -0.4]])
    new = dom.move(pos, act)
    torch.testing.assert_close(new, torch.tensor([[5.6, 5.8], [10.0, 5.0], [5.3, 4.6]]))
    axis = rover.RoverDomain(RoverConfig(world_size=10.0, move_clip="axis"))
    torch.testing.assert_close(axis.move(pos[:1], act[:1]), torch.tensor([[6.0, 6.0]]))


def test_domain_hot_path_equals_pure_functions():
    from difference_rewards.domains.configs import RoverConfig

    cfg = RoverConfig(n_rovers=5, n_pois=4, world_size=6.0, radius=3.0, sensor_radius=2.5)
    dom = rover.RoverDomain(cfg, dtype=torch.float64)
    g = [torch.Generator().manual_seed(s) for s in (0, 1)]
    pois = dom.draw_pois(g)
    pos = dom.draw_starts(g, 3) + torch.randn(2, 3, 5, 2, dtype=torch.float64, generator=g[0])
    pp, pv = pois[0][:, None], pois[1][:, None]
    torch.testing.assert_close(dom.observe(pos, pois), rover.sensors(pos, pp, pv, 1.0, 2.5))
    out = dom.evaluate(pos, pois)
    torch.testing.assert_close(out.G, rover.step_reward(pos, pp, pv, 1.0, 3.0))
    torch.testing.assert_close(dom.difference(out), rover.step_difference(pos, pp, pv, 1.0, 3.0))
