"""Deliver a bundle to robots as a ROS 2 node (rclpy) and collect their answers.

The bundle archive goes out as ``std_msgs/msg/UInt8MultiArray`` on
``/<robot>/dr_policy/bundle`` (reliable, transient local: a robot that starts while
the push waits still gets it); each robot answers on ``/<robot>/dr_policy/status``
with a JSON Status naming the bundle's sha256. rclpy comes from a sourced ROS 2 or
from the ``ros`` extra (the ``ros-*`` wheels on PyPI).
"""
from __future__ import annotations

import array
import json
import time
from pathlib import Path

from dr_robot import topics
from dr_robot.bundle import MANIFEST, SENSOR_LAYOUT, BundleError, Status, pack, sha256, unpack, verify

from .registry import DeployError

NO_RCLPY = ("dr-deploy push speaks ROS 2 through rclpy, which this Python cannot import: source a ROS 2 "
            "installation (`source /opt/ros/$ROS_DISTRO/setup.bash`) or `pip install 'difference-rewards[ros]'` "
            "(Python 3.11 on Linux)")


def checked_archive(bundle: Path) -> bytes:
    """The bundle folder as the archive robots get, refused here if any robot would
    refuse it whatever its key and limits (so a broken bundle never leaves)."""
    if not Path(bundle).is_dir():
        raise DeployError(f"{bundle} {'is not a folder' if Path(bundle).exists() else 'does not exist'}: "
                          "give the folder `dr-deploy export` wrote")
    try:
        data = pack(Path(bundle))
        files = unpack(data)
        manifest = json.loads(files.get(MANIFEST, b"{}"))
        signature = manifest.get("signature") if isinstance(manifest, dict) else None
        signed_by = signature.get("public_key", "") if isinstance(signature, dict) else ""
        verify(files, SENSOR_LAYOUT, 0, [signed_by] if isinstance(signed_by, str) and signed_by else [], limits=None)
    except (BundleError, ValueError, AttributeError) as e:
        raise DeployError(f"{bundle} is not a valid bundle: {e}") from e
    return data


def push(bundle: Path, robots: list[str], timeout: float = 30.0, domain_id: int | None = None,
         on_status=None) -> dict[str, Status | None]:
    """Publish ``bundle`` to every robot; wait up to ``timeout`` s for their answers.

    Returns robot -> Status (accepted or rejected with a reason), or None if the robot
    did not answer. ``domain_id`` None: ``$ROS_DOMAIN_ID``, as any ROS 2 node."""
    data = checked_archive(bundle)
    bundle_id = sha256(data)
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from std_msgs.msg import String, UInt8MultiArray
    except ImportError as e:
        raise DeployError(f"{NO_RCLPY} ({e})") from None
    from dr_robot.ros import latched_qos

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    answers: dict[str, Status | None] = {r: None for r in robots}

    def on_answer(robot, msg):
        try:
            status = Status.from_json(msg.data)
        except (ValueError, TypeError):
            return  # not ours
        # an older bundle's answer is not this one's, nor another robot's (a status is not authenticated:
        # any participant could publish one; SROS2 closes that, see deploy/README.md)
        if status.bundle_id == bundle_id and status.robot == robot and answers[robot] is None:
            answers[robot] = status
            if on_status:
                on_status(status)

    try:
        node = rclpy.create_node("dr_deploy_push", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        msg = UInt8MultiArray()
        msg.data = array.array("B", data)  # one buffer, not a Python int per byte
        pubs = [node.create_publisher(UInt8MultiArray, topics.scoped(r, topics.BUNDLE), latched_qos()) for r in robots]
        for r in robots:
            node.create_subscription(String, topics.scoped(r, topics.STATUS),
                                     lambda m, r=r: on_answer(r, m), latched_qos())
        for pub in pubs:
            pub.publish(msg)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(a is None for a in answers.values()):
            try:
                executor.spin_once(timeout_sec=min(0.1, max(0.0, deadline - time.monotonic())))
            except ExternalShutdownException:
                pass
            if not context.ok():  # shut down from outside
                raise KeyboardInterrupt
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return answers
