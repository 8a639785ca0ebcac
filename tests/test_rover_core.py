"""The numpy rover contract (dr_robot.rover_core) and POI broadcasting of the pure functions.

The contract is checked against the slow loops of test_rover_domain, the torch
simulator against the contract, and the robot package is run with torch made
unimportable.
"""
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from difference_rewards.domains import rover
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.learners.configs import CCEAConfig
from difference_rewards.nets import MLPShape, forward, layers_forward, to_layers
from dr_robot import rover_core
from conftest import trusted_key
from test_rover_domain import ref_global, ref_sensors, ref_step, scene


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("radius", [None, 2.5])
def test_contract_sensors_match_the_slow_loops_and_the_simulator(seed, radius):
    rovers, pois, vals = scene(seed)
    got = rover_core.sensors(rovers, pois, vals, 1.0, radius)
    np.testing.assert_allclose(got, ref_sensors(rovers, pois, vals, 1.0, radius), rtol=1e-12)
    np.testing.assert_allclose(rover.sensors(rovers, pois, vals, 1.0, radius), got, rtol=1e-12)
    # the simulator's float32 hot path (what training sees) agrees to float32 precision
    sim32 = rover.sensors(torch.tensor(rovers, dtype=torch.float32), torch.tensor(pois, dtype=torch.float32),
                          torch.tensor(vals, dtype=torch.float32), 1.0, radius)
    np.testing.assert_allclose(sim32.numpy(), got, rtol=2e-5, atol=1e-6)


def test_contract_quadrants_follow_the_angle_convention():
    dx = np.array([1.0, 0.0, -1.0, 0.0, 0.0, 1.0, -1.0, -1.0, 1.0])
    dy = np.array([0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 1.0, -1.0, -1.0])
    masks = np.stack(rover_core.quadrant_masks(dx, dy))
    assert (masks.sum(0) == 1).all()
    assert masks.argmax(0).tolist() == [0, 1, 2, 3, 0, 0, 1, 2, 3]


def _forms(rng, B=3, T=4, N=5, P=6):
    """POIs and values in each broadcast form, with the per-(b, t) POIs they mean."""
    traj = rng.uniform(0, 8, (B, T, N, 2))
    shared = rng.uniform(0, 8, (P, 2)), rng.uniform(0.5, 1.5, P)
    per_b = rng.uniform(0, 8, (B, P, 2)), rng.uniform(0.5, 1.5, (B, P))
    per_bt = rng.uniform(0, 8, (B, T, P, 2)), rng.uniform(0.5, 1.5, (B, T, P))
    return traj, {
        "[P,2]": (shared, lambda b, t: (shared[0], shared[1])),
        "[B,P,2]": (per_b, lambda b, t: (per_b[0][b], per_b[1][b])),
        "[B,T,P,2]": (per_bt, lambda b, t: (per_bt[0][b, t], per_bt[1][b, t])),
    }


@pytest.mark.parametrize("form", ["[P,2]", "[B,1,P,2]", "[B,T,P,2]"])
def test_step_functions_broadcast_pois_like_numpy(form):
    """Positions ``[B, T, N, 2]`` (any leading axes) with POIs broadcasting against them."""
    traj, forms = _forms(np.random.default_rng(1))
    if form == "[B,1,P,2]":
        (pp, pv), at = forms["[B,P,2]"]
        pp, pv = pp[:, None], pv[:, None]
    else:
        (pp, pv), at = forms[form]
    B, T, N = traj.shape[:3]
    sens = rover.sensors(traj, pp, pv, 1.0)
    core = rover_core.sensors(traj, pp, pv, 1.0)
    G_t = rover.step_reward(traj, pp, pv, 1.0)
    D_t = rover.step_difference(traj, pp, pv, 1.0)
    assert sens.shape == core.shape == (B, T, N, 8) and G_t.shape == (B, T) and D_t.shape == (B, T, N)
    for b in range(B):
        for t in range(T):
            p, v = at(b, t)
            np.testing.assert_allclose(sens[b, t], ref_sensors(traj[b, t], p, v, 1.0), rtol=1e-10)
            np.testing.assert_allclose(core[b, t], ref_sensors(traj[b, t], p, v, 1.0), rtol=1e-10)
            assert G_t[b, t] == pytest.approx(ref_step(traj[b, t], p, v, 1.0), rel=1e-10)
            for i in range(N):
                without = np.delete(traj[b, t], i, axis=0)
                want = ref_step(traj[b, t], p, v, 1.0) - ref_step(without, p, v, 1.0)
                assert D_t[b, t, i] == pytest.approx(want, abs=1e-9)


def test_step_functions_take_per_episode_pois_for_one_step():
    traj, forms = _forms(np.random.default_rng(4))
    (pp, pv), at = forms["[B,P,2]"]
    step = traj[:, 0]  # [B, N, 2] with POIs [B, P, 2]
    G_t = rover.step_reward(step, pp, pv, 1.0)
    for b in range(len(step)):
        assert G_t[b] == pytest.approx(ref_step(step[b], *at(b, 0), 1.0), rel=1e-10)
    with pytest.raises(RuntimeError):  # [B, T, N, 2] against [B, P, 2] does not broadcast, as in numpy
        rover.step_reward(traj, pp, pv, 1.0)


@pytest.mark.parametrize("aggregate", ["sum", "max"])
@pytest.mark.parametrize("form", ["[P,2]", "[B,P,2]", "[B,T,P,2]"])
def test_episode_functions_broadcast_pois_like_numpy(form, aggregate):
    """An episode ``[B, T, N, 2]``: POIs without a step axis are shared by the T steps."""
    traj, forms = _forms(np.random.default_rng(2))
    (pp, pv), at = forms[form]
    B, T, N = traj.shape[:3]
    G = rover.global_reward(traj, pp, pv, 1.0, None, aggregate)
    D = rover.difference_rewards(traj, pp, pv, 1.0, None, aggregate)
    assert G.shape == (B,) and D.shape == (B, N)

    def ref(b, episode):
        if form != "[B,T,P,2]":  # shared by the steps: the slow loop of test_rover_domain
            p, v = at(b, 0)
            return ref_global(episode, p, v, 1.0, None, aggregate)
        if aggregate == "sum":
            return sum(ref_step(episode[t], *at(b, t), 1.0) for t in range(T))
        P = pp.shape[-2]  # per POI j (its position may change per step), its best step
        return sum(max(ref_step(episode[t], at(b, t)[0][j:j + 1], at(b, t)[1][j:j + 1], 1.0) for t in range(T))
                   for j in range(P))

    for b in range(B):
        assert G[b] == pytest.approx(ref(b, traj[b]), rel=1e-10)
        for i in range(N):
            assert D[b, i] == pytest.approx(ref(b, traj[b]) - ref(b, np.delete(traj[b], i, axis=1)), abs=1e-9)


def test_contract_policy_equals_the_simulators_networks():
    rng = np.random.default_rng(3)
    hidden, lim = 16, 1.7
    flat = rng.normal(size=(3, 4, rover_core.n_params(hidden))).astype(np.float32)
    obs = rng.uniform(0, 2, (3, 4, 8)).astype(np.float32)
    got = rover_core.policy_forward(flat, obs, np.float32(lim))
    shape = MLPShape(rover_core.OBS_DIM, hidden, rover_core.ACT_DIM)
    flat_t, obs_t = torch.as_tensor(flat), torch.as_tensor(obs)
    np.testing.assert_allclose(forward(shape, flat_t, obs_t, out_tanh=True).numpy() * lim, got, atol=2e-6)
    # the training hot path: compute-layout layers, what CCEA's act() runs
    np.testing.assert_allclose(layers_forward(to_layers(shape, flat_t), obs_t, out_tanh=True).numpy() * lim,
                               got, atol=2e-6)


def test_policy_sizes_and_spec():
    for h in (1, 4, 16, 32):
        assert rover_core.hidden_units(rover_core.n_params(h)) == h
    for bad in (0, 1, 12, 179):
        with pytest.raises(ValueError):
            rover_core.hidden_units(bad)
    from difference_rewards import Config, Experiment
    from difference_rewards.approximators.configs import NoApproximatorConfig
    from difference_rewards.rewards.configs import GlobalRewardConfig

    cfg = Config(domain=RoverConfig(n_rovers=3, n_pois=2, move_limit=0.5), reward=GlobalRewardConfig(),
                 learner=CCEAConfig(generations=1, population_size=2, hidden=8),
                 approximator=NoApproximatorConfig(), log_every=1, progress="off")
    spec = Experiment(cfg).run().spec
    assert spec == rover_core.policy_spec(8, 0.5, "norm", 1.0, None, 25.0)
    assert spec["observation"] == rover_core.SENSOR_LAYOUT and spec["n_params"] == rover_core.n_params(8)
    json.dumps(spec)  # written as policy_spec.json


ROBOT_WITHOUT_TORCH = r"""
import json, sys
sys.modules["torch"] = None  # any `import torch` now raises ImportError
import numpy as np
import dr_robot.hub_node, dr_robot.policy_node  # the nodes' modules import without ROS 2 or torch
import cryptography  # signature checks: the one package beside numpy and onnxruntime
from dr_robot.slot import PolicySlot
from dr_robot.hub import QuadrantHub
from dr_robot.policy import GoalPlanner, OnnxPolicy

bundle, robots, key = sys.argv[1], sys.argv[2].split(","), sys.argv[3]
data = open(bundle, "rb").read()
slot = PolicySlot(robots[1], 1, OnnxPolicy, trusted_keys=[key])
status = slot.offer(data)
hub = QuadrantHub(robots, metres_per_unit=1.0)
for k, r in enumerate(robots):
    hub.update_pose(r, 10.0 + 2 * k, 12.0 - k, 0.3 * k)
hub.set_pois([(5.0, 5.0), (20.0, 15.0), (11.0, 12.5), (3.0, 22.0)])
s = hub.sensors()[robots[1]]
policy, manifest = slot.active()
d = policy.displacement(s)
goal = GoalPlanner(1.0, 1.0, 25.0).goal(d, *hub.poses[robots[1]])
print(json.dumps({"status": status.state, "reason": status.reason, "sensors": s.tolist(),
                  "displacement": d.tolist(), "goal": list(goal), "torch": "torch" in sys.modules and sys.modules["torch"] is not None}))
"""


def test_robot_package_runs_with_torch_unimportable(trained_bundle, tmp_path):
    from dr_robot.bundle import pack

    archive = tmp_path / "bundle.zip"
    archive.write_bytes(pack(trained_bundle))
    robots = ["robot0", "robot1", "robot2"]
    proc = subprocess.run([sys.executable, "-c", ROBOT_WITHOUT_TORCH, str(archive), ",".join(robots),
                           trusted_key(trained_bundle)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "accepted", out["reason"]
    assert out["torch"] is False
    # the same sensors and action as the simulator side computes for that scene
    pos = np.array([[10.0 + 2 * k, 12.0 - k] for k in range(3)])
    pois = np.array([(5.0, 5.0), (20.0, 15.0), (11.0, 12.5), (3.0, 22.0)])
    want = rover.sensors(pos, pois, np.ones(len(pois)))[1]
    np.testing.assert_allclose(out["sensors"], want, rtol=1e-6)
    manifest = json.loads((trained_bundle / "manifest.json").read_text())
    champion = None
    from dr_deploy.export import load_policy

    uri = f"sqlite:///{trained_bundle.parent / 'mlflow.db'}"
    champion = load_policy(uri, manifest["model"]["run_id"])["champion"][manifest["trial"], 1]
    ref = rover_core.policy_forward(champion, np.float32(want), np.float32(manifest["action"]["move_limit"]))
    np.testing.assert_allclose(out["displacement"], ref, atol=1e-5)
