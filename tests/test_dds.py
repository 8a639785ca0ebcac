"""ROS 2 messages over real Cyclone DDS on loopback: encoding and an end-to-end push."""
import os
import random
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import trusted_key
from dr_deploy.dds import LOOPBACK, Float32MultiArray, MultiArrayDimension, MultiArrayLayout, String, UInt8MultiArray

pytestmark = pytest.mark.slow


def test_cdr_bytes_equal_ros2_serialisation():
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[T["std_msgs/msg/MultiArrayDimension"](label="x", size=3, stride=3)],
                                                data_offset=0)
    data = bytes(range(7))
    ours = UInt8MultiArray(MultiArrayLayout([MultiArrayDimension("x", 3, 3)], 0), list(data)).serialize()
    ref = ts.serialize_cdr(T["std_msgs/msg/UInt8MultiArray"](layout=layout, data=np.frombuffer(data, np.uint8)),
                           "std_msgs/msg/UInt8MultiArray")
    assert bytes(ours) == bytes(ref)
    assert bytes(String('{"state": "accepted"}').serialize()) == bytes(
        ts.serialize_cdr(T["std_msgs/msg/String"](data='{"state": "accepted"}'), "std_msgs/msg/String"))
    f = [0.5, 1.25, 3.0]
    ref = ts.serialize_cdr(T["std_msgs/msg/Float32MultiArray"](layout=T["std_msgs/msg/MultiArrayLayout"](
        dim=[], data_offset=0), data=np.array(f, np.float32)), "std_msgs/msg/Float32MultiArray")
    assert bytes(Float32MultiArray(MultiArrayLayout([], 0), f).serialize()) == bytes(ref)
    assert UInt8MultiArray.deserialize(bytes(ours)).data == list(data)


@pytest.fixture
def dds_env():
    """Loopback-only DDS on a domain of its own, for every process of the test."""
    return {**os.environ, "CYCLONEDDS_URI": LOOPBACK, "ROS_DOMAIN_ID": str(random.randint(1, 200)), "CI": "true"}


def _robot(env, robot, index, seconds=40, key=None):
    return subprocess.Popen([sys.executable, "-m", "dr_deploy.emulator", "--robot", robot, "--rover-index", str(index),
                             "--seconds", str(seconds), "--domain-id", env["ROS_DOMAIN_ID"], "--trusted-key", key],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _push(env, bundle, robots, timeout):
    return subprocess.Popen([sys.executable, "-m", "dr_deploy.cli", "push", str(bundle), "--robots", robots,
                             "--timeout", str(timeout), "--domain-id", env["ROS_DOMAIN_ID"]],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_push_reaches_two_robots_one_started_late(trained_bundle, dds_env):
    key = trusted_key(trained_bundle)
    early = _robot(dds_env, "robot1", 0, key=key)
    push = _push(dds_env, trained_bundle, "robot1,robot2", 30)
    time.sleep(4)  # robot2 boots after the bundle went out: transient local still delivers it
    late = _robot(dds_env, "robot2", 1, key=key)
    out, err = push.communicate(timeout=60)
    for p in (early, late):
        p.terminate()
    logs = [p.communicate(timeout=10)[0] for p in (early, late)]
    assert push.returncode == 0, out + err
    assert "robot1: accepted" in out and "robot2: accepted" in out and "accepted by all 2 robots" in out
    assert "accepted" in logs[0] and "accepted" in logs[1]


def test_push_names_robots_that_reject_or_do_not_answer(trained_bundle, dds_env, tmp_path):
    key = trusted_key(trained_bundle)
    ok = _robot(dds_env, "robot1", 0, key=key)
    bad = _robot(dds_env, "robot3", 9, key=key)  # no such rover slot in a 3-rover bundle
    push = _push(dds_env, trained_bundle, "robot1,robot3,ghost", 8)
    out, err = push.communicate(timeout=60)
    for p in (ok, bad):
        p.terminate()
        p.communicate(timeout=10)
    assert push.returncode == 1
    assert "robot1: accepted" in out
    assert "robot3: rejected: no policy for rover slot 9" in err and "ghost: no answer within 8s" in err
    assert "not accepted by robot3, ghost" in err
    # a broken bundle never leaves the workstation
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "manifest.json").write_text("{}")
    refused = _push(dds_env, broken, "robot1", 5)
    out, err = refused.communicate(timeout=60)
    assert refused.returncode == 2 and "is not a valid bundle" in err


def test_a_robot_keeps_answering_after_a_push_process_exits(trained_bundle, dds_env):
    """When a push exits, DDS hands the robot a data-less sample (its writer is gone);
    the robot must skip it and answer the next push."""
    robot = _robot(dds_env, "robot1", 0, key=trusted_key(trained_bundle))
    try:
        for attempt in range(2):
            push = _push(dds_env, trained_bundle, "robot1", 20)
            out, err = push.communicate(timeout=60)
            assert push.returncode == 0, (attempt, out, err)
            time.sleep(1.0)  # the first writer's disposal reaches the robot
        assert robot.poll() is None, "the robot process died"
    finally:
        robot.terminate()
        log = robot.communicate(timeout=10)[0]
    assert log.count("accepted") == 2 and "Traceback" not in log, log
