"""Promote, export, bundle checks, hub and closed loop (deploy/)."""
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import dr_train, trusted_key
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.domains.rover import RoverDomain, global_reward, sensors
from difference_rewards.nets import MLPShape, forward
from dr_deploy.export import export, load_policy
from dr_deploy.registry import DeployError, history, promote, resolve
from dr_deploy.signing import PRIVATE, keygen, load_key
from dr_robot.bundle import MANIFEST, pack, sha256
from dr_robot.signing import SIGNATURE
from dr_robot.hub import QuadrantHub
from dr_robot.policy import GoalPlanner, OnnxPolicy
from dr_robot.slot import PolicySlot

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny trained 3-rover run, promoted @hardware and exported (metres_per_unit 0.5)."""
    root = tmp_path_factory.mktemp("deploy")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    proc = dr_train(["domain=rover", "reward=difference", "scale=smoke", "domain.n_rovers=3", "domain.n_pois=4",
                     "trials=2", f"tracking.uri={uri}", "tracking.experiment=dep"], root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    v = promote(uri, experiment="dep", reason="test")
    keygen(root / "keys")
    key = root / "keys" / PRIVATE
    manifest = export(uri, root / "b1", key, metres_per_unit=0.5)
    return {"uri": uri, "root": root, "version": v, "bundle": root / "b1", "manifest": manifest, "key": key,
            "trusted": [trusted_key(root / "b1")]}


def test_export_writes_one_onnx_per_rover_with_parity_and_hashes(trained):
    m, b = trained["manifest"], trained["bundle"]
    assert [p["file"] for p in m["policies"]] == ["rover_0.onnx", "rover_1.onnx", "rover_2.onnx"]
    assert m["parity"]["samples"] == 10_000 and m["parity"]["max_abs_err"] <= 1e-5
    assert m["model"]["version"] == trained["version"].version and m["model"]["alias"] == "hardware"
    assert m["action"]["metres_per_unit"] == 0.5 and m["config_digest"]
    for name, digest in m["files"].items():
        assert sha256((b / name).read_bytes()) == digest
    # the model really runs in onnxruntime and equals the simulator's policy
    p = load_policy(trained["uri"], m["model"]["run_id"])
    flat = torch.as_tensor(p["champion"][m["trial"], 1])
    obs = np.random.default_rng(0).random((500, 8)).astype(np.float32) * 3
    ref = forward(MLPShape(8, 16, 2), flat, torch.as_tensor(obs), out_tanh=True).numpy() * m["action"]["move_limit"]
    got = OnnxPolicy((b / "rover_1.onnx").read_bytes(), m).displacement(obs)
    assert np.abs(got - ref).max() <= 1e-5


def test_export_refuses_a_failed_parity_an_existing_folder_and_a_run_without_policy(trained):
    uri, root = trained["uri"], trained["root"]
    with pytest.raises(DeployError, match="parity check failed"):
        export(uri, root / "strict", trained["key"], tolerance=1e-12)
    assert not (root / "strict").exists() and not list(root.glob(".strict.*"))
    with pytest.raises(DeployError, match="exists"):
        export(uri, trained["bundle"], trained["key"])
    proc = dr_train(["scale=smoke", f"tracking.uri={uri}", "tracking.experiment=bar"], root)
    assert proc.returncode == 0
    with pytest.raises(DeployError, match="is a bar run: only rover CCEA runs carry a policy"):
        promote(uri, experiment=None, run_id=_only_run(uri, "bar"))


def _only_run(uri, experiment):
    from mlflow.tracking import MlflowClient

    c = MlflowClient(uri)
    return c.search_runs([c.get_experiment_by_name(experiment).experiment_id])[0].info.run_id


def test_promote_again_moves_the_alias_and_keeps_history(trained):
    uri = trained["uri"]
    first = trained["version"]
    second = promote(uri, run_id=first.run_id, reason="retrained")
    run_id, v = resolve(uri, "rover-policy", "hardware")
    assert v.version == second.version != first.version and run_id == first.run_id
    rows = {v.version: (v, aliases) for v, aliases in history(uri, "rover-policy")}
    assert rows[second.version][1] == ["hardware"] and rows[first.version][1] == []
    assert rows[first.version][0].tags["reason"] == "test" and rows[second.version][0].tags["reason"] == "retrained"
    assert rows[first.version][0].tags["promoted_by"]
    promote(uri, run_id=first.run_id, alias="hardware", reason="roll back")  # a rollback is a promotion too


def _tampered(src: Path, dst: Path, edit) -> bytes:
    shutil.copytree(src, dst)
    edit(dst)
    return pack(dst)


def test_tampered_bundles_are_rejected_and_the_old_policy_stays(trained, tmp_path):
    b = trained["bundle"]
    slot = PolicySlot("robot2", 1, OnnxPolicy, store=tmp_path / "store", trusted_keys=trained["trusted"])
    good = slot.offer(pack(b))
    assert good.state == "accepted" and good.bundle_id == sha256(pack(b))
    active, manifest = slot.active()
    kept = slot.stored(good.bundle_id).read_bytes()

    def flip_byte(d):
        data = bytearray((d / "rover_1.onnx").read_bytes())
        data[len(data) // 2] ^= 0xFF
        (d / "rover_1.onnx").write_bytes(bytes(data))

    def nine_sensors(d):  # signed by the trusted key, so the layout check is what refuses it
        m = json.loads((d / MANIFEST).read_text())
        m["observation"]["layout"].append("extra_q0")
        text = json.dumps(m).encode()
        (d / MANIFEST).write_bytes(text)
        (d / SIGNATURE).write_bytes(load_key(trained["key"]).sign(text))

    def other_version(d):  # the manifest of another export over these files
        export(trained["uri"], tmp_path / "b2", trained["key"], trial=1 - trained["manifest"]["trial"])
        shutil.copy(tmp_path / "b2" / MANIFEST, d / MANIFEST)
        shutil.copy(tmp_path / "b2" / SIGNATURE, d / SIGNATURE)

    def old_format(d):
        m = json.loads((d / MANIFEST).read_text())
        m["format"] = "difference-rewards/bundle/v0"
        (d / MANIFEST).write_text(json.dumps(m))

    cases = {
        "sha256 of rover_1.onnx does not match": flip_byte,
        "the bundle has 9 sensors": nine_sensors,
        "rover_2.onnx listed in the manifest is missing": lambda d: (d / "rover_2.onnx").unlink(),
        "does not match the manifest": other_version,
        "bundle format 'difference-rewards/bundle/v0'": old_format,
    }
    for k, (reason, edit) in enumerate(cases.items()):
        status = slot.offer(_tampered(b, tmp_path / f"t{k}", edit))
        assert status.state == "rejected" and reason in status.reason, (reason, status.reason)
        assert slot.active() == (active, manifest) and slot.bundle_id == good.bundle_id
    assert slot.offer(b"not a zip").reason.startswith("not a bundle archive")
    assert (PolicySlot("robot9", 7, OnnxPolicy, trusted_keys=trained["trusted"]).offer(pack(b)).reason
            == "no policy for rover slot 7: the bundle has 3")
    assert slot.stored(good.bundle_id).read_bytes() == kept and len(list((tmp_path / "store").glob("*.zip"))) == 1


def test_hub_sensors_equal_the_simulator_on_random_scenes():
    rng = np.random.default_rng(5)
    for _ in range(20):
        n, p, mpu = rng.integers(1, 6), rng.integers(0, 6), rng.uniform(0.2, 2.0)
        radius = None if rng.random() < 0.5 else rng.uniform(2, 8)
        pos, poi = rng.random((n, 2)) * 20, rng.random((p, 2)) * 20
        robots = [f"r{k}" for k in range(n)]
        hub = QuadrantHub(robots, mpu, 1.0, radius)
        yaw = rng.uniform(-math.pi, math.pi, n)
        for k, r in enumerate(robots):
            hub.update_pose(r, *(pos[k] * mpu), yaw[k])
        # half the POIs come from the map, half as people robot 0 detected in its base frame
        split = p // 2
        hub.set_pois(poi[:split] * mpu)
        c, s = math.cos(yaw[0]), math.sin(yaw[0])
        rel = (poi[split:] - pos[0]) * mpu
        hub.set_detections("r0", np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], -1))
        got = hub.sensors()
        want = sensors(pos, poi, np.ones(p), 1.0, radius)
        for k, r in enumerate(robots):
            np.testing.assert_allclose(got[r], want[k], rtol=1e-5, atol=1e-6)


def test_goal_planner_clips_scales_and_rotates_into_the_base_frame():
    plan = GoalPlanner(metres_per_unit=0.5, max_step=0.5, arena=10.0)
    bx, by, yaw = plan.goal([2.0, 0.0], 5.0, 5.0, math.pi / 2)  # 1 m east, clipped to 0.5; robot faces north
    assert (bx, by) == pytest.approx((0.0, -0.5)) and yaw == pytest.approx(-math.pi / 2)
    assert plan.world_step([0.0, 1.0], 5.0, 9.9) == pytest.approx((0.0, 0.1))  # kept inside the arena


def test_closed_loop_hub_policy_robot_reproduces_the_simulator(trained):
    """Hub + ONNX policy + a simulated robot that drives to each goal: the trained
    team's G from the same start. Tolerance 1e-4 relative: both sides compute in
    float32 (ONNX vs torch, float64 hub sensors vs float32), and over 25 steps the
    measured gap was 1e-7 of G (positions within 1e-5 units), so 1e-4 leaves a wide
    margin while any real mismatch (a frame, a scale, a sensor order) moves G by far more."""
    m, b = trained["manifest"], trained["bundle"]
    p = load_policy(trained["uri"], m["model"]["run_id"])
    cfg = p["cfg"].domain
    dom = RoverDomain(RoverConfig(**{k: getattr(cfg, k) for k in RoverConfig.__dataclass_fields__}))
    poi_pos, poi_val = (a[m["trial"]] for a in p["pois"])
    champion = torch.as_tensor(p["champion"][m["trial"]])  # [N, P]
    rng = np.random.default_rng(2)
    start = cfg.world_size / 2 + cfg.start_box * (rng.random((cfg.n_rovers, 2)) - 0.5)
    # the simulator
    pos = torch.as_tensor(start, dtype=torch.float32)[None, None]
    pois = (torch.as_tensor(poi_pos)[None], torch.as_tensor(poi_val)[None])
    sim = [pos[0, 0].numpy()]
    for _ in range(cfg.steps):
        obs = dom.observe(pos, pois)
        act = forward(MLPShape(8, 16, 2), champion, obs[0, 0], out_tanh=True) * cfg.move_limit
        pos = dom.move(pos, act[None, None])
        sim.append(pos[0, 0].numpy())
    G_sim = float(global_reward(np.stack(sim[1:]), poi_pos, poi_val, cfg.delta_min))
    # the robots
    mpu = m["action"]["metres_per_unit"]
    robots = [f"robot{k + 1}" for k in range(cfg.n_rovers)]
    hub = QuadrantHub(robots, mpu, m["observation"]["delta_min"], m["observation"]["sensor_radius"])
    hub.set_pois(poi_pos * mpu)
    slots = [PolicySlot(r, k, OnnxPolicy, trusted_keys=trained["trusted"]) for k, r in enumerate(robots)]
    assert all(s.offer(pack(b)).state == "accepted" for s in slots)
    plan = GoalPlanner(mpu, m["action"]["move_limit"] * mpu, m["action"]["arena_metres"])
    poses = {r: [*(start[k] * mpu), rng.uniform(-math.pi, math.pi)] for k, r in enumerate(robots)}
    trail = []
    for _ in range(cfg.steps):
        for r, (x, y, yaw) in poses.items():
            hub.update_pose(r, x, y, yaw)
        values = hub.sensors()
        for slot in slots:
            x, y, yaw = poses[slot.robot]
            bx, by, gyaw = plan.goal(slot.active()[0].displacement(values[slot.robot]), x, y, yaw)
            c, s = math.cos(yaw), math.sin(yaw)  # the robot drives to the goal given in its base frame
            poses[slot.robot] = [x + c * bx - s * by, y + s * bx + c * by, yaw + gyaw]
        trail.append([poses[r][:2] for r in robots])
    G_robots = float(global_reward(np.array(trail) / mpu, poi_pos, poi_val, cfg.delta_min))
    print(f"closed loop: G robots {G_robots:.6f}, simulator {G_sim:.6f}, relative gap {abs(G_robots / G_sim - 1):.2e}, "
          f"max position gap {np.abs(np.array(trail) / mpu - np.stack(sim[1:])).max():.2e} units")
    assert G_robots == pytest.approx(G_sim, rel=1e-4)
    assert np.abs(np.array(trail) / mpu - np.stack(sim[1:])).max() < 1e-3


def test_push_refuses_bad_arguments_and_a_python_without_rclpy(trained, monkeypatch, capsys):
    from dr_deploy.cli import main

    b = str(trained["bundle"])
    keys = trained["root"] / "robot-keys"
    keygen(keys, "robot1")
    monkeypatch.setenv("DR_ROBOT_KEYS", str(keys))
    for robots, timeout, needle in [("robot 1", "5", "'robot 1'"), ("1robot", "5", "'1robot'"), (",", "5", "no robot"),
                                    ("r\u00e9bot", "5", "r\u00e9bot"), ("robot1", "nan", "--timeout"),
                                    ("robot1", "-1", "--timeout"), ("robot1", "inf", "--timeout"),
                                    ("r" * 201, "5", "at most 200 characters")]:
        assert main(["push", b, "--robots", robots, "--timeout", timeout]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, err
    for domain in ("300", "-5"):
        assert main(["push", b, "--robots", "robot1", "--domain-id", domain]) == 2
        assert "--domain-id must be a ROS 2 domain" in capsys.readouterr().err
    assert main(["push", str(trained["root"] / "nothing"), "--robots", "robot1"]) == 2
    assert "does not exist" in capsys.readouterr().err
    # push believes only signed answers: without the robots' public keys it does not start
    assert main(["push", b, "--robots", "robot1,robot2", "--timeout", "5"]) == 2
    err = capsys.readouterr().err
    assert "no public key for robot2 in" in err and "dr-deploy keygen --robot robot2" in err, err
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")  # the middleware would print its own errors for this one
    assert main(["push", b, "--robots", "robot1", "--timeout", "5"]) == 2
    assert "$ROS_DOMAIN_ID ('300') must be a ROS 2 domain" in capsys.readouterr().err
    monkeypatch.delenv("ROS_DOMAIN_ID")
    monkeypatch.delenv("DR_ROBOT_KEYS")
    assert main(["status", "--robots", "robot1"]) == 2
    assert "give --robot-keys" in capsys.readouterr().err
    monkeypatch.setenv("DR_ROBOT_KEYS", str(keys))
    monkeypatch.setitem(sys.modules, "rclpy", None)  # what `import rclpy` meets where ROS 2 is absent
    assert main(["push", b, "--robots", "robot1"]) == 2
    err = capsys.readouterr().err
    assert "rclpy" in err and "difference-rewards[ros]" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("code", [0, 1])
def test_a_ros_shutdown_that_hangs_ends_the_command_with_its_own_code_after_all_is_said(code):
    """DDS can hang in its shutdown (ros2/rclpy#944 and kin): push and status say
    everything first, then give the shutdown CLOSE_SECONDS and exit with their code."""
    script = (f"import sys, time\nfrom dr_deploy import fleet\nfleet.CLOSE_SECONDS = 1.0\n"
              f"fleet._OPEN.append(lambda: time.sleep(60))\nprint('robot1: accepted')\nfleet.finish({code})\n"
              f"print('not reached')\n")
    t = time.monotonic()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=30)
    assert time.monotonic() - t < 20
    assert done.returncode == code and done.stdout == "robot1: accepted\n"
    assert done.stderr.strip() == "dr-deploy: ROS 2 did not shut down within 1 s; exiting without it"
