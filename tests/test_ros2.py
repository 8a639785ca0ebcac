"""The push and the robot nodes under real ROS 2: rclpy processes over Fast DDS on loopback.

Every node is its own process, as on a robot: ``dr_robot.policy_node`` for three
robots, ``dr_robot.hub_node``, a world (odometry, POIs and a Nav2 ``NavigateToPose``
action server, ``ros2_harness.py``) and ``dr-deploy push``. ``nav2_msgs`` is
generated from Nav2's own ``NavigateToPose.action`` with the rosidl wheels and cmake.
One scenario runs once for the module; each test checks one part of it.
"""
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import trusted_key

pytestmark = [pytest.mark.slow, pytest.mark.integration]
if sys.version_info[:2] != (3, 11) or not sys.platform.startswith("linux"):
    pytest.skip("ROS 2's PyPI wheels are cp311 Linux only", allow_module_level=True)
import rclpy  # noqa: E402  (where the wheels exist, CI installs them: a missing rclpy fails here)

ROOT = Path(__file__).resolve().parents[1]
POSE = (3.0, 4.0, 0.7)  # robot1 in the map frame: metres, radians
SCOUT = (5.5, 2.0, -1.2)  # a second robot the hub senses
POIS = [[6.0, 2.5], [1.0, 7.0], [4.5, 4.5]]
MPU = 0.5  # metres per world unit of the exported bundle


@pytest.fixture(scope="module")
def nav2_msgs(tmp_path_factory):
    """Install prefix of nav2_msgs (NavigateToPose only) built from deploy/ros2/nav2_msgs."""
    build = tmp_path_factory.mktemp("nav2_build")
    prefix = build / "install"
    env = {**os.environ, "AMENT_PREFIX_PATH": sys.prefix, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    for cmd in ([shutil.which("cmake") or "cmake", *generator, str(ROOT / "deploy/ros2/nav2_msgs"), "-DBUILD_TESTING=OFF",
                 f"-DCMAKE_INSTALL_PREFIX={prefix}", f"-DCMAKE_PREFIX_PATH={sys.prefix}",
                 f"-DPython3_EXECUTABLE={sys.executable}"],
                ["cmake", "--build", ".", "--target", "install", "--parallel", "2"]):
        proc = subprocess.run(cmd, cwd=build, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return prefix


def _prepend(var, value):
    return os.pathsep.join([str(value), *filter(None, [os.environ.get(var)])])


@pytest.fixture(scope="module")
def ros_env(nav2_msgs):
    """Loopback discovery, a domain of its own, and the generated nav2_msgs on the paths."""
    site = nav2_msgs / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(random.randint(1, 200)),
           "PYTHONPATH": _prepend("PYTHONPATH", site), "LD_LIBRARY_PATH": _prepend("LD_LIBRARY_PATH", nav2_msgs / "lib"),
           "AMENT_PREFIX_PATH": os.pathsep.join([str(nav2_msgs), sys.prefix]), "PYTHONUNBUFFERED": "1"}
    env.pop("RMW_IMPLEMENTATION", None)  # ROS 2's default middleware, as on a stock robot
    return env


class Proc:
    """A child process whose output lines are collected as they come."""

    def __init__(self, cmd, env, cwd=None):
        self.p = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.out, self.err = [], []
        self.threads = [threading.Thread(target=self._read, args=(s, lines), daemon=True)
                        for s, lines in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for t in self.threads:
            t.start()

    def _read(self, stream, lines):
        for line in stream:
            lines.append(line.rstrip("\n"))

    def events(self, kind):
        return [e for e in map(json.loads, (line for line in self.out if line.startswith("{"))) if e["kind"] == kind]

    def wait_for(self, test, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if test():
                return True
            if self.p.poll() is not None:
                break
            time.sleep(0.1)
        return test()

    def finish(self, timeout=60):
        self.p.wait(timeout=timeout)
        for t in self.threads:
            t.join(timeout=5)
        return self.p.returncode, "\n".join(self.out), "\n".join(self.err)

    def interrupt(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        return self.finish(20)


def _params(tmp, robot, index, key):
    f = tmp / f"{robot}.yaml"
    f.write_text(json.dumps({"/**": {"ros__parameters": {"robot": robot, "rover_index": index,
                                                          "trusted_keys": [key], "max_step": 5.0}}}))
    return f


def _policy(env, tmp, robot, index, key):
    return Proc([sys.executable, "-m", "dr_robot.policy_node", "--ros-args", "-r", f"__ns:=/{robot}",
                 "--params-file", str(_params(tmp, robot, index, key))], env)


def _push(env, bundle, robots, timeout):
    return Proc([sys.executable, "-m", "dr_deploy.cli", "push", str(bundle), "--robots", robots,
                 "--timeout", str(timeout)], env)


def _publish(env, data: bytes, oversize: bool = False):
    """Publish ``data`` as a bundle archive to robot1 from a node of the test's own
    (no checks on this side, as an attacker on the domain); return the robot's
    answer (a Status dict) or None."""
    import array
    import hashlib

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String, UInt8MultiArray

    from dr_robot.ros import latched_qos

    digest = hashlib.sha256(data).hexdigest()
    ctx = rclpy.Context()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    answer = []
    try:
        node = rclpy.create_node("dr_test_junk", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        node.create_subscription(String, "/robot1/dr_policy/status",
                                 lambda m: answer.extend(s for s in [json.loads(m.data)] if s["bundle_id"] == digest
                                                         or oversize and "over the" in s["reason"]),
                                 latched_qos())
        msg = UInt8MultiArray()
        msg.data = array.array("B", data)
        node.create_publisher(UInt8MultiArray, "/robot1/dr_policy/bundle", latched_qos()).publish(msg)
        deadline = time.monotonic() + 20
        while not answer and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return answer[0] if answer else None


def _peak_rss_mib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024


@pytest.fixture(scope="module")
def scenario(trained_bundle, ros_env, tmp_path_factory):
    """Run the whole deployment once; return what every process said and did."""
    from dr_deploy.export import export
    from dr_deploy.signing import PRIVATE
    from dr_robot.bundle import pack

    tmp = tmp_path_factory.mktemp("ros2")
    root = trained_bundle.parent
    uri = f"sqlite:///{root / 'mlflow.db'}"
    bundle = tmp / "bundle"  # metres_per_unit 0.5, so metres and world units differ
    export(uri, bundle, root / "keys" / PRIVATE, metres_per_unit=MPU)
    tampered = tmp / "tampered"
    shutil.copytree(bundle, tampered)
    model = tampered / "rover_0.onnx"
    data = bytearray(model.read_bytes())
    data[len(data) // 2] ^= 0xFF
    model.write_bytes(bytes(data))
    manifest = json.loads((bundle / "manifest.json").read_text())
    key = trusted_key(trained_bundle)
    env = ros_env
    r = {"manifest": manifest, "uri": uri}
    world = Proc([sys.executable, str(ROOT / "tests" / "ros2_harness.py"), "--robot", "robot1", "--pose", *map(str, POSE),
                  "--other", "scout", *map(str, SCOUT), "--pois", json.dumps(POIS)], env)
    obs = manifest["observation"]
    hub_params = tmp / "hub.yaml"
    hub_params.write_text(json.dumps({"/**": {"ros__parameters": {
        "robots": ["robot1", "scout"], "metres_per_unit": MPU, "delta_min": obs["delta_min"],
        "sensor_radius": obs["sensor_radius"] or 0.0, "rate": 5.0}}}))
    hub = Proc([sys.executable, "-m", "dr_robot.hub_node", "--ros-args", "--params-file", str(hub_params)], env)
    robot1 = _policy(env, tmp, "robot1", 0, key)
    robot3 = _policy(env, tmp, "robot3", 9, key)  # a slot the 3-rover bundle lacks
    nodes = {"world": world, "hub": hub, "robot1": robot1, "robot3": robot3}
    try:
        assert world.wait_for(lambda: world.events("ready"), 60), world.err
        push = _push(env, bundle, "robot1,robot2,robot3", 40)
        time.sleep(4)  # robot2 boots after the bundle went out
        nodes["robot2"] = _policy(env, tmp, "robot2", 1, key)
        r["push"] = push.finish(90)
        assert world.wait_for(lambda: len(world.events("goal")) >= 2, 30), (world.out[-5:], robot1.err[-5:])
        r["tampered_push"] = _push(env, tampered, "robot1", 20).finish(60)  # refused before it leaves
        r["tampered"] = _publish(env, pack(tampered))  # sent anyway, as by another process on the domain
        r["after_tampered"] = time.monotonic()
        world.wait_for(lambda: any(g["t"] > r["after_tampered"] + 0.5 for g in world.events("goal")), 20)
        rss_before = _peak_rss_mib(robot1.p.pid)
        r["junk"] = _publish(env, os.urandom(2**20))
        r["junk_rss_mib"] = (rss_before, _peak_rss_mib(robot1.p.pid))
        # over the archive bound: refused before rclpy builds it (its id is the raw message's sha256)
        r["huge"] = _publish(env, os.urandom(33 * 2**20), oversize=True)
        r["after_junk"] = time.monotonic()
        world.wait_for(lambda: any(g["t"] > r["after_junk"] + 0.5 for g in world.events("goal")), 20)
    finally:
        r["exits"] = {name: p.interrupt() for name, p in nodes.items()}
    r["goals"], r["sensors"] = world.events("goal"), world.events("sensors")
    return r


def test_push_is_accepted_even_by_a_robot_started_after_it(scenario):
    rc, out, err = scenario["push"]
    assert "robot1: accepted" in out and "robot2: accepted" in out, out + err
    assert "accepted" in scenario["exits"]["robot2"][2]  # its own log: rclpy logs to stderr


def test_a_robot_whose_slot_the_bundle_lacks_rejects_it(scenario):
    rc, out, err = scenario["push"]
    assert rc == 1
    assert "robot3: rejected: no policy for rover slot 9: the bundle has 3" in err
    assert "not accepted by robot3" in err and "robot1" not in err.split("not accepted by")[1]


def test_a_tampered_bundle_is_rejected_and_the_old_policy_keeps_driving(scenario):
    rc, out, err = scenario["tampered_push"]
    assert rc == 2 and "sha256 of rover_0.onnx does not match the manifest" in err, out + err
    assert scenario["tampered"] is not None, "robot1 did not answer the tampered bundle"
    assert scenario["tampered"]["state"] == "rejected"
    assert "sha256 of rover_0.onnx does not match the manifest" in scenario["tampered"]["reason"]
    later = [g for g in scenario["goals"] if g["t"] > scenario["after_tampered"] + 0.5]
    assert later, "no goal after the rejected push"
    _assert_goals_are_the_simulators(scenario, later)


def test_a_hostile_message_is_rejected_without_growing_the_robot(scenario):
    assert scenario["junk"] is not None and scenario["junk"]["state"] == "rejected"
    assert "zip" in scenario["junk"]["reason"]
    before, after = scenario["junk_rss_mib"]
    assert after - before < 64, f"peak RSS grew {before:.0f} -> {after:.0f} MiB on a 1 MiB message"
    assert any(g["t"] > scenario["after_junk"] + 0.5 for g in scenario["goals"])
    huge = scenario["huge"]
    assert huge is not None and huge["state"] == "rejected" and "-byte message, over the 33554432-byte bound" in huge["reason"], huge


def _simulator(scenario):
    """The simulator's sensors for robot1 and its move in metres (map frame)."""
    from difference_rewards.domains.configs import RoverConfig
    from difference_rewards.domains.rover import RoverDomain, sensors
    from difference_rewards.nets import MLPShape, forward
    from dr_deploy.export import check_spec, load_policy

    m = scenario["manifest"]
    p = load_policy(scenario["uri"], m["model"]["run_id"])
    cfg = p["cfg"].domain
    dom = RoverDomain(RoverConfig(**{k: getattr(cfg, k) for k in RoverConfig.__dataclass_fields__}))
    pos = np.array([POSE[:2], SCOUT[:2]]) / MPU  # world units
    poi = np.array(POIS) / MPU
    radius = m["observation"]["sensor_radius"]
    obs = torch.as_tensor(np.asarray(sensors(pos, poi, np.ones(len(poi)), m["observation"]["delta_min"], radius)),
                          dtype=torch.float32)
    champion = torch.as_tensor(p["champion"][m["trial"]])[0]  # rover slot 0 = robot1
    act = forward(MLPShape(8, check_spec(p["spec"]), 2), champion, obs[0], out_tanh=True) * cfg.move_limit
    here = torch.as_tensor(pos[0], dtype=torch.float32)
    return obs[0].numpy(), ((dom.move(here, act) - here) * MPU).numpy()


def _assert_goals_are_the_simulators(scenario, goals):
    _, step = _simulator(scenario)
    c, s = math.cos(POSE[2]), math.sin(POSE[2])
    want = (c * step[0] + s * step[1], -s * step[0] + c * step[1])  # the map-frame step in robot1's base frame
    for g in goals:
        assert g["frame"] == "base_link"
        assert (g["x"], g["y"]) == pytest.approx(want, abs=1e-5)
        assert g["yaw"] == pytest.approx(math.atan2(want[1], want[0]), abs=1e-4)


def test_the_goal_for_published_odometry_and_sensors_is_the_simulators_step_in_metres(scenario):
    assert len(scenario["goals"]) >= 2
    _, step = _simulator(scenario)
    assert np.hypot(*step) > 0.05  # a real move, so the comparison means something
    _assert_goals_are_the_simulators(scenario, scenario["goals"])


def test_the_hub_publishes_the_simulators_sensor_values(scenario):
    want, _ = _simulator(scenario)
    assert scenario["sensors"], "the hub published nothing"
    assert want.any()
    for msg in scenario["sensors"]:
        np.testing.assert_allclose(msg["values"], want, rtol=1e-5, atol=1e-6)


def test_sigint_ends_every_node_without_a_traceback(scenario):
    for name, (rc, out, err) in scenario["exits"].items():
        assert rc == 0, f"{name} exited {rc}: {err[-2000:]}"
        assert "Traceback" not in err + out, f"{name}: {err[-2000:]}"


def test_nodes_refuse_bad_parameters_in_one_line(ros_env, tmp_path, trained_bundle):
    key = trusted_key(trained_bundle)
    cases = {
        "policy rover_index -1": ("dr_robot.policy_node", {"rover_index": -1, "trusted_keys": [key]}, "rover_index"),
        "policy max_step text": ("dr_robot.policy_node", {"max_step": "abc", "trusted_keys": [key]}, "max_step"),
        "policy trusted_keys text": ("dr_robot.policy_node", {"trusted_keys": key}, "trusted_keys"),
        "hub no robots": ("dr_robot.hub_node", {"robots": []}, "robots"),
        "hub rate 0": ("dr_robot.hub_node", {"rate": 0.0}, "rate"),
        "hub bad name": ("dr_robot.hub_node", {"robots": ["bad name"]}, "bad name"),
    }
    procs = {}
    for name, (module, params, _) in cases.items():
        f = tmp_path / f"{len(procs)}.yaml"
        f.write_text(json.dumps({"/**": {"ros__parameters": params}}))
        procs[name] = Proc([sys.executable, "-m", module, "--ros-args", "--params-file", str(f)], ros_env)
    for name, p in procs.items():
        rc, out, err = p.finish(60)
        lines = [line for line in err.splitlines() if line.strip()]
        assert rc == 1 and "Traceback" not in err and len(lines) == 1 and cases[name][2] in lines[0], (name, rc, err)
    # an integer where a float is expected is a float: max_step 5 starts
    f = tmp_path / "int.yaml"
    f.write_text(json.dumps({"/**": {"ros__parameters": {"max_step": 5, "trusted_keys": [key]}}}))
    ok = Proc([sys.executable, "-m", "dr_robot.policy_node", "--ros-args", "-r", "__ns:=/robot7", "--params-file", str(f)],
              ros_env)
    # up when it says so (a Ctrl-C before its handler is set would end it otherwise)
    assert ok.wait_for(lambda: any("ready: robot robot7" in line and "/robot7/dr_policy/bundle" in line
                                   for line in ok.err), 60), ok.err
    assert ok.interrupt()[0] == 0


def test_sigterm_ends_a_waiting_push_in_one_line(ros_env, trained_bundle):
    push = _push(ros_env, trained_bundle, "ghost", 60)
    time.sleep(3)
    push.p.send_signal(signal.SIGTERM)
    rc, out, err = push.finish(30)
    assert rc == 130 and err.strip() == "dr-deploy push: interrupted", (rc, out, err)
