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
from dr_deploy.signing import keygen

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
        """Ctrl-C, then its exit; one that has not ended 20 s later is killed (so the
        fixture leaks no process) and its exit is None, which the SIGINT test reports."""
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        try:
            return self.finish(20)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait(10)
            return None, "\n".join(self.out), "\n".join(self.err) + "\n(no exit within 20 s of SIGINT: killed)"


def _params(tmp, robot, index, key):
    f = tmp / f"{robot}.yaml"
    f.write_text(json.dumps({"/**": {"ros__parameters": {
        "robot": robot, "rover_index": index, "trusted_keys": [key], "max_step": 5.0,
        "bundle_dir": str(tmp / "store" / robot), "robot_key": str(tmp / "robots" / f"{robot}.pem")}}}))
    return f


def _policy(env, tmp, robot, index, key):
    return Proc([sys.executable, "-m", "dr_robot.policy_node", "--ros-args", "-r", f"__ns:=/{robot}",
                 "--params-file", str(_params(tmp, robot, index, key))], env)


def _deploy(env, *args, timeout=None):
    return Proc([sys.executable, "-m", "dr_deploy.cli", *map(str, args)], env)


def _push(env, tmp, bundle, robots, timeout):
    return _deploy(env, "push", bundle, "--robots", robots, "--robot-keys", tmp / "robots", "--timeout", timeout)


def _offer(env, robots_dir, data: bytes = b"", text: str | None = None):
    """Offer ``data`` (or a raw ``text`` as the archive parameter) to robot1's
    load_bundle service from a node of the test's own, as any node on the domain could
    (no checks on this side); return robot1's answer, its seal checked, or None."""
    import base64
    import secrets

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from dr_robot import wire
    from dr_robot.answer import open_sealed

    ctx = rclpy.Context()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    answer = None
    try:
        node = rclpy.create_node("dr_test_offer", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        client = node.create_client(wire.LoadBundle, "/robot1/dr_policy/load_bundle")
        assert client.wait_for_service(timeout_sec=20)
        for _ in range(5):  # a request right after discovery can be lost
            nonce = secrets.token_hex(16)
            request = wire.load_request(data, nonce)
            if text is not None:
                request.parameters[1].value.string_value = text
            fut = client.call_async(request)
            deadline = time.monotonic() + 10
            while not fut.done() and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.1)
            if fut.done():
                pub = (robots_dir / "robot1.pub").read_text()
                answer = open_sealed(wire.sealed_of_load(fut.result()), "robot1", pub, nonce).__dict__
                break
            client.remove_pending_request(fut)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return answer


def _attacker(env, *args):
    proc = Proc([sys.executable, str(ROOT / "tests" / "ros2_attacker.py"), *map(str, args)], env)
    proc.tool = True  # the test's own hostile node, not one of the robot stack's
    return proc


def _peak_rss_mib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024


def _goals_after(world, t, n=1, timeout=20):
    """Wait for ``n`` goals sent after ``t`` (monotonic); return them."""
    world.wait_for(lambda: len([g for g in world.events("goal") if g["t"] > t]) >= n, timeout)
    return [g for g in world.events("goal") if g["t"] > t]


def _flip_middle_byte(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def scenario(trained_bundle, ros_env, tmp_path_factory):
    """Run the whole deployment once; return what every process said and did.

    Versions: v1 is trial A's team (the fixture's promotion), v2 trial B's; v3..v7
    trial B again, pushed under a junk flood; then a roll-back to trial A by
    `dr-deploy promote --run` and `export` (v8). robot1 restarts twice: once to take up
    its stored bundle, once with that file tampered."""
    from dr_deploy.export import export
    from dr_deploy.registry import promote
    from dr_deploy.signing import PRIVATE
    from dr_robot.bundle import pack

    tmp = tmp_path_factory.mktemp("ros2")
    root = trained_bundle.parent
    shutil.copy(root / "mlflow.db", tmp / "mlflow.db")  # model versions of its own; the run's artifacts stay put
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    sign = root / "keys" / PRIVATE
    for robot in ("robot1", "robot2", "robot3", "robot9"):
        keygen(tmp / "robots", robot)  # robot9 is provisioned but never starts: an impostor answers for it
    keygen(tmp / "mallory", "mallory")
    bundles = {1: tmp / "v1"}  # metres_per_unit 0.5, so metres and world units differ
    m1 = export(uri, bundles[1], sign, metres_per_unit=MPU)
    trial_a, trial_b = m1["trial"], 1 - m1["trial"]
    rid = m1["model"]["run_id"]
    for v in range(2, 8):
        promote(uri, run_id=rid, reason=f"v{v}")
        bundles[v] = tmp / f"v{v}"
        assert export(uri, bundles[v], sign, metres_per_unit=MPU, trial=trial_b)["version"] == v
    tampered = tmp / "tampered"
    shutil.copytree(bundles[1], tampered)
    _flip_middle_byte(tampered / "rover_0.onnx")
    key = trusted_key(trained_bundle)
    env = ros_env
    r = {"manifest": m1, "uri": uri, "trials": (trial_a, trial_b), "tmp": tmp, "start": time.monotonic()}
    world = Proc([sys.executable, str(ROOT / "tests" / "ros2_harness.py"), "--robot", "robot1", "--pose", *map(str, POSE),
                  "--other", "scout", *map(str, SCOUT), "--pois", json.dumps(POIS)], env)
    obs = m1["observation"]
    hub_params = tmp / "hub.yaml"
    hub_params.write_text(json.dumps({"/**": {"ros__parameters": {
        "robots": ["robot1", "scout"], "metres_per_unit": MPU, "delta_min": obs["delta_min"],
        "sensor_radius": obs["sensor_radius"] or 0.0, "rate": 5.0, "poi_value": 1.0}}}))
    hub = Proc([sys.executable, "-m", "dr_robot.hub_node", "--ros-args", "--params-file", str(hub_params)], env)
    robot1 = _policy(env, tmp, "robot1", 0, key)
    robot3 = _policy(env, tmp, "robot3", 9, key)  # a slot the 3-rover bundle lacks
    impostor = _attacker(env, "impostor", "--robot", "robot9", "--key", tmp / "mallory" / "mallory.pem")
    nodes = {"world": world, "hub": hub, "robot1": robot1, "robot3": robot3, "impostor": impostor}
    ended = {}
    try:
        assert world.wait_for(lambda: world.events("ready"), 60), world.err
        push = _push(env, tmp, bundles[1], "robot1,robot2,robot3", 40)
        time.sleep(4)  # robot2 boots after the push started
        nodes["robot2"] = _policy(env, tmp, "robot2", 1, key)
        r["push"] = push.finish(90)
        assert world.wait_for(lambda: len(world.events("goal")) >= 2, 30), (world.out[-5:], robot1.err[-5:])
        # an impostor answers "accepted" for robot9, which never runs: running beside the rest
        spoofed = _push(env, tmp, bundles[1], "robot9", 8)
        r["tampered_push"] = _push(env, tmp, tampered, "robot1", 20).finish(60)  # refused before it leaves
        r["tampered"] = _offer(env, tmp / "robots", pack(tampered))  # sent anyway, as by another node on the domain
        r["after_tampered"] = time.monotonic()
        _goals_after(world, r["after_tampered"] + 0.5)
        rss_before = _peak_rss_mib(robot1.p.pid)
        r["junk"] = _offer(env, tmp / "robots", os.urandom(2**20))
        r["junk_rss_mib"] = (rss_before, _peak_rss_mib(robot1.p.pid))
        rss_before = _peak_rss_mib(robot1.p.pid)
        r["huge"] = _offer(env, tmp / "robots", text="A" * (45 * 2**20))  # over the bound: refused before decoding
        r["huge_rss_mib"] = (rss_before, _peak_rss_mib(robot1.p.pid))
        r["before_v2"] = time.monotonic()
        r["push_v2"] = _push(env, tmp, bundles[2], "robot1", 30).finish(60)
        r["after_v2"] = time.monotonic()
        _goals_after(world, r["after_v2"] + 0.5)
        r["spoofed"] = spoofed.finish(60)
        # the explicit roll-back, made meanwhile: trial A's weights again, as a new, higher version
        rollback = _deploy(env, "--tracking-uri", uri, "promote", "--run", rid, "--reason", "roll back")
        # 50 junk requests and 50 junk topic messages every 50 ms while five new versions go out
        r["flood_start"] = time.monotonic()
        flood = _attacker(env, "flood", "--robot", "robot1", "--burst", 50, "--period", 0.05)
        assert flood.wait_for(lambda: any('"ready"' in line for line in flood.out), 30), flood.err
        time.sleep(1)
        r["flood_pushes"], r["flood_push_seconds"] = [], []
        for v in range(3, 8):
            t = time.monotonic()
            r["flood_pushes"].append(_push(env, tmp, bundles[v], "robot1", 60).finish(90))
            r["flood_push_seconds"].append(time.monotonic() - t)
        r["flood"] = flood.interrupt()
        r["promote"] = rollback.finish(120)
        export_v8 = _deploy(env, "--tracking-uri", uri, "export", "--out", tmp / "v8", "--key", sign,
                            "--metres-per-unit", MPU, "--trial", trial_a)
        replay = _attacker(env, "replay", "--robot", "robot1", "--archive", _archive(tmp, bundles[1]))
        r["replay_v1"] = replay.finish(60)
        r["status"] = _deploy(env, "status", "--robots", "robot1,robot2,robot3", "--robot-keys", tmp / "robots").finish(60)
        r["export"] = export_v8.finish(120)
        r["before_v8"] = time.monotonic()
        r["push_v8"] = _push(env, tmp, tmp / "v8", "robot1", 30).finish(60)
        r["after_v8"] = time.monotonic()
        _goals_after(world, r["after_v8"] + 0.5)
        # reboot: the stored bundle drives again, the floor holds
        ended["robot1 (first run)"] = robot1.interrupt()
        r["restart"] = time.monotonic()
        nodes["robot1"] = robot1 = _policy(env, tmp, "robot1", 0, key)
        r["resumed"] = _goals_after(world, r["restart"], timeout=30)
        r["restart_log"] = list(robot1.err)
        r["replay_v7"] = _attacker(env, "replay", "--robot", "robot1", "--archive", _archive(tmp, bundles[7])).finish(60)
        # reboot with the stored bundle tampered: refused in one line, no goals, until the recorded bundle comes again
        ended["robot1 (second run)"] = robot1.interrupt()
        (stored,) = (tmp / "store" / "robot1").glob("*.zip")  # the archive its record names, under its sha256
        _flip_middle_byte(stored)
        nodes["robot1"] = robot1 = _policy(env, tmp, "robot1", 0, key)
        assert robot1.wait_for(lambda: any("ready: robot robot1" in line for line in robot1.err), 30), robot1.err
        r["tampered_start"] = time.monotonic()
        status = _deploy(env, "status", "--robots", "robot1", "--robot-keys", tmp / "robots")
        time.sleep(2.5)  # goals come 5 a second (the hub's rate) when there is a policy
        r["tampered_status"] = status.finish(60)
        r["tampered_log"] = list(robot1.err)
        r["before_v8_again"] = time.monotonic()
        r["push_v8_again"] = _push(env, tmp, tmp / "v8", "robot1", 30).finish(60)
        r["after_v8_again"] = time.monotonic()
        _goals_after(world, r["after_v8_again"] + 0.5)
    finally:
        r["exits"] = {**ended, **{name: p.interrupt() for name, p in nodes.items() if not getattr(p, "tool", False)}}
        r["tool_exits"] = {name: p.interrupt() for name, p in nodes.items() if getattr(p, "tool", False)}
    r["goals"], r["sensors"] = world.events("goal"), world.events("sensors")
    return r


def _archive(tmp, bundle):
    from dr_robot.bundle import pack

    path = tmp / f"{bundle.name}.zip"
    path.write_bytes(pack(bundle))
    return path


def _between(scenario, start, end=None):
    return [g for g in scenario["goals"] if g["t"] > scenario[start] + 0.5 and (end is None or g["t"] < scenario[end])]


def test_push_is_accepted_even_by_a_robot_started_after_it(scenario):
    rc, out, err = scenario["push"]
    assert "robot1: accepted" in out and "robot2: accepted" in out, out + err
    assert "accepted" in scenario["exits"]["robot2"][2]  # its own log: rclpy logs to stderr


def test_a_robot_whose_slot_the_bundle_lacks_rejects_it(scenario):
    rc, out, err = scenario["push"]
    assert rc == 1
    assert "robot3: rejected: no policy for rover slot 9: the bundle has 3" in err
    assert "not accepted by robot3" in err and "robot1" not in err.split("not accepted by")[1]
    assert "[WARN]" in next(line for line in scenario["exits"]["robot3"][2].splitlines() if "rejected" in line)


def test_a_tampered_bundle_is_rejected_and_the_old_policy_keeps_driving(scenario):
    rc, out, err = scenario["tampered_push"]
    assert rc == 2 and "sha256 of rover_0.onnx does not match the manifest" in err, out + err
    assert scenario["tampered"] is not None, "robot1 did not answer the tampered bundle"
    assert scenario["tampered"]["state"] == "rejected"
    assert "sha256 of rover_0.onnx does not match the manifest" in scenario["tampered"]["reason"]
    later = _between(scenario, "after_tampered", "before_v2")
    assert later, "no goal after the rejected push"
    _assert_goals_are_the_simulators(scenario, later, scenario["trials"][0])


def test_a_hostile_message_is_rejected_without_growing_the_robot(scenario):
    assert scenario["junk"] is not None and scenario["junk"]["state"] == "rejected"
    assert "zip" in scenario["junk"]["reason"]
    before, after = scenario["junk_rss_mib"]
    assert after - before < 64, f"peak RSS grew {before:.0f} -> {after:.0f} MiB on a 1 MiB message"
    huge = scenario["huge"]
    assert huge is not None and huge["state"] == "rejected", huge
    assert "-character archive, over the 33554432-byte bound" in huge["reason"], huge
    before, after = scenario["huge_rss_mib"]
    print(f"peak RSS of robot1 {before:.0f} -> {after:.0f} MiB on a 45 MiB request")


def test_five_pushes_under_a_junk_flood_are_all_accepted_and_reported(scenario):
    for v, (rc, out, err) in zip(range(3, 8), scenario["flood_pushes"]):
        assert rc == 0 and "robot1: accepted" in out, (v, out, err)
    rc, out, err = scenario["flood"]
    counts = json.loads([line for line in out.splitlines() if '"sensor_messages"' in line][-1])
    # sensor messages of the wrong length are dropped, said at WARN, and the robot drives on
    assert counts["sensor_messages"] >= 100
    log = scenario["exits"]["robot1 (first run)"][2]
    assert "a sensor message of 3 values dropped (the policy reads 8)" in log and "Traceback" not in log
    assert _between(scenario, "after_v2", "before_v8")
    print(f"flood: {counts['requests']} junk requests and {counts['messages']} junk topic messages; the pushes took "
          + ", ".join(f"{t:.1f}" for t in scenario["flood_push_seconds"]) + " s (the command's whole run)")
    assert counts["requests"] >= 1000 and counts["messages"] >= 1000, counts


def test_a_replayed_older_bundle_is_refused_even_after_a_restart(scenario):
    rc, out, err = scenario["replay_v1"]
    answer = json.loads(out.strip().splitlines()[-1])
    assert answer["state"] == "rejected", answer
    assert answer["reason"] == "bundle version 1 is older than the running version 7", answer
    answer = json.loads(scenario["replay_v7"][1].strip().splitlines()[-1])
    assert answer["reason"] == "bundle version 7 is older than the running version 8", answer
    # and it drove the versions it accepted: v2's weights (trial B) until the roll-back
    _assert_goals_are_the_simulators(scenario, _between(scenario, "after_v2", "before_v8"), scenario["trials"][1])


def test_the_explicit_roll_back_is_a_new_version_with_the_old_weights(scenario):
    assert scenario["promote"][0] == 0, scenario["promote"]
    rc, out, err = scenario["export"]
    assert rc == 0 and "version 8," in out, out + err
    rc, out, err = scenario["push_v8"]
    assert rc == 0 and "robot1: accepted" in out, out + err
    _assert_goals_are_the_simulators(scenario, _between(scenario, "after_v8", "restart"), scenario["trials"][0])


def test_a_restarted_robot_drives_its_stored_policy_within_5_s(scenario):
    resumed = scenario["resumed"]
    assert resumed, "no goal after the restart"
    gap = resumed[0]["t"] - scenario["restart"]
    print(f"first goal {gap:.2f} s after the restarted policy node was started")
    assert gap < 5.0
    assert any("running the stored bundle version 8" in line for line in scenario["restart_log"]), scenario["restart_log"]
    _assert_goals_are_the_simulators(scenario, resumed, scenario["trials"][0])


def test_a_tampered_stored_bundle_is_refused_in_one_line_until_a_push(scenario):
    refused = [line for line in scenario["tampered_log"] if "the stored bundle is refused" in line]
    assert len(refused) == 1 and "[WARN]" in refused[0], scenario["tampered_log"]
    assert not _between(scenario, "tampered_start", "before_v8_again"), "goals from a refused stored bundle"
    rc, out, err = scenario["tampered_status"]
    assert rc == 0 and out.startswith("robot1: no policy; last refusal") and "the stored bundle is refused" in out, out
    rc, out, err = scenario["push_v8_again"]
    assert rc == 0 and "robot1: accepted" in out, out + err  # the recorded version, pushed again
    _assert_goals_are_the_simulators(scenario, _between(scenario, "after_v8_again"), scenario["trials"][0])


def test_an_impostors_accepted_is_refused_and_push_names_the_robot(scenario):
    rc, out, err = scenario["spoofed"]
    assert rc == 1 and "accepted" not in out, out + err
    assert "robot9: refused an answer not signed by robot9's key" in err, err
    assert "error: not accepted by robot9" in err


def test_status_prints_what_each_robot_runs_from_its_signed_answer(scenario):
    rc, out, err = scenario["status"]
    assert rc == 0, out + err
    lines = dict(line.split(": ", 1) for line in out.strip().splitlines())
    assert lines["robot1"].startswith("version 7 (sha256 ") and "since 20" in lines["robot1"]
    assert "last refusal" in lines["robot1"] and "bundle version 1 is older than the running version 7" in lines["robot1"]
    assert lines["robot2"].startswith("version 1 (sha256 ")
    assert lines["robot3"].startswith("no policy; last refusal") and "no policy for rover slot 9" in lines["robot3"]


def _simulator(scenario, trial):
    """The simulator's sensors for robot1 and its move in metres (map frame) under
    ``trial``'s champion team."""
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
    champion = torch.as_tensor(p["champion"][trial])[0]  # rover slot 0 = robot1
    act = forward(MLPShape(8, check_spec(p["spec"]), 2), champion, obs[0], out_tanh=True) * cfg.move_limit
    here = torch.as_tensor(pos[0], dtype=torch.float32)
    return obs[0].numpy(), ((dom.move(here, act) - here) * MPU).numpy()


def _assert_goals_are_the_simulators(scenario, goals, trial):
    assert goals, "no goals in this phase"
    _, step = _simulator(scenario, trial)
    c, s = math.cos(POSE[2]), math.sin(POSE[2])
    want = (c * step[0] + s * step[1], -s * step[0] + c * step[1])  # the map-frame step in robot1's base frame
    for g in goals:
        assert g["frame"] == "base_link"
        assert (g["x"], g["y"]) == pytest.approx(want, abs=1e-5)
        assert g["yaw"] == pytest.approx(math.atan2(want[1], want[0]), abs=1e-4)


def test_the_goal_for_published_odometry_and_sensors_is_the_simulators_step_in_metres(scenario):
    trial_a, trial_b = scenario["trials"]
    _, step_a = _simulator(scenario, trial_a)
    _, step_b = _simulator(scenario, trial_b)
    assert np.hypot(*step_a) > 0.05  # a real move, so the comparison means something
    assert np.hypot(*(step_a - step_b)) > 1e-3  # and the two teams' moves differ, so a phase shows which one drove
    _assert_goals_are_the_simulators(scenario, _between(scenario, "start", "after_tampered"), trial_a)


def test_the_hub_publishes_the_simulators_sensor_values(scenario):
    want, _ = _simulator(scenario, scenario["trials"][0])
    hubs = [msg for msg in scenario["sensors"] if msg["t"] < scenario["flood_start"]]  # the flood sends its own
    assert hubs, "the hub published nothing"
    assert want.any()
    for msg in hubs:
        np.testing.assert_allclose(msg["values"], want, rtol=1e-5, atol=1e-6)


def test_sigint_ends_every_node_without_a_traceback(scenario):
    for name, (rc, out, err) in scenario["exits"].items():
        assert rc == 0, f"{name} exited {rc}: {err[-2000:]}"
        assert "Traceback" not in err + out, f"{name}: {err[-2000:]}"


def _readable_key(tmp_path):
    keygen(tmp_path / "loose", "robot1")
    (tmp_path / "loose" / "robot1.pem").chmod(0o644)
    return tmp_path / "loose" / "robot1.pem"


def test_nodes_refuse_bad_parameters_in_one_line(ros_env, tmp_path, trained_bundle):
    key = trusted_key(trained_bundle)
    cases = {
        "policy rover_index -1": ("dr_robot.policy_node", {"rover_index": -1, "trusted_keys": [key]}, "rover_index"),
        "policy max_step text": ("dr_robot.policy_node", {"max_step": "abc", "trusted_keys": [key]}, "max_step"),
        "policy trusted_keys text": ("dr_robot.policy_node", {"trusted_keys": key}, "trusted_keys"),
        "hub no robots": ("dr_robot.hub_node", {"robots": []}, "robots"),
        "hub rate 0": ("dr_robot.hub_node", {"rate": 0.0}, "rate"),
        "hub bad name": ("dr_robot.hub_node", {"robots": ["bad name"]}, "bad name"),
        "hub poi_value nan": ("dr_robot.hub_node", {"poi_value": float("nan")}, "poi_value"),
        "policy no robot_key": ("dr_robot.policy_node", {"trusted_keys": [key]}, "robot_key"),
        "policy robot_key readable by others": ("dr_robot.policy_node", {"trusted_keys": [key], "robot_key": str(
            _readable_key(tmp_path))}, "chmod 600"),
        "policy robot_key missing": ("dr_robot.policy_node", {"trusted_keys": [key], "robot_key": str(
            tmp_path / "nothing.pem")}, "No such file"),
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
    keygen(tmp_path, "robot7")
    f.write_text(json.dumps({"/**": {"ros__parameters": {"max_step": 5, "trusted_keys": [key],
                                                         "robot_key": str(tmp_path / "robot7.pem")}}}))
    ok = Proc([sys.executable, "-m", "dr_robot.policy_node", "--ros-args", "-r", "__ns:=/robot7", "--params-file", str(f)],
              ros_env)
    # up when it says so (a Ctrl-C before its handler is set would end it otherwise)
    assert ok.wait_for(lambda: any("ready: robot robot7" in line and "/robot7/dr_policy/load_bundle" in line
                                   for line in ok.err), 60), ok.err
    assert ok.interrupt()[0] == 0


def test_sigterm_ends_a_waiting_push_in_one_line(ros_env, trained_bundle, tmp_path):
    keygen(tmp_path / "robots", "ghost")
    push = _push(ros_env, tmp_path, trained_bundle, "ghost", 60)
    time.sleep(3)
    push.p.send_signal(signal.SIGTERM)
    rc, out, err = push.finish(30)
    assert rc == 130 and err.strip() == "dr-deploy push: interrupted", (rc, out, err)
