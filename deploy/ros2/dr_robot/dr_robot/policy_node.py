"""rclpy node: run the active bundle's policy and send each step to Nav2.

Subscribes ``quadrant_sensors`` (from the hub) and ``odom``; for each sensor vector
sends a ``NavigateToPose`` goal in ``base_frame`` (a new one replaces the last).
Serves ``/<robot>/dr_policy/load_bundle`` (a bundle in, the robot's signed answer out)
and ``/<robot>/dr_policy/status`` (its signed report), as ``wire`` lays them out. At
start it takes up the stored bundle, if one passes today's checks. All the decisions
are in :class:`~dr_robot.slot.PolicySlot` and :class:`~dr_robot.policy.GoalPlanner`;
this file only moves messages.
"""
from __future__ import annotations

from pathlib import Path

from . import topics
from .answer import Answer, clean_nonce, seal, utc_now
from .bundle import Limits
from .policy import GoalPlanner, OnnxPolicy, quaternion_from_yaw
from .ros import Throttled, log_lines, pose_from_odometry, read_parameters, refuse, service_qos, spin
from .signing import SignatureError, key_id, load_private_key, public_hex
from .slot import PolicySlot, StoreError


def main(args=None) -> None:
    from rclpy.action import ActionClient  # rclpy first: without ROS 2 this is the import that fails
    from rclpy.node import Node
    from nav2_msgs.action import NavigateToPose
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float32MultiArray

    from . import wire

    class PolicyNode(Node):
        def __init__(self):
            super().__init__("dr_policy")
            try:
                p = read_parameters(self, {"robot": self.get_namespace().strip("/") or "robot", "rover_index": 0,
                                           "base_frame": "base_link", "max_step": 1.0, "max_arena": 50.0,
                                           "bundle_dir": "", "trusted_keys": [""], "robot_key": ""})
                self.robot = topics.check_robot(p["robot"])
                if p["rover_index"] < 0:
                    raise ValueError(f"parameter rover_index: must be >= 0, got {p['rover_index']}")
                if not p["robot_key"]:
                    raise ValueError(f"parameter robot_key: give the file of this robot's private key, which signs "
                                     f"its answers (dr-deploy keygen --robot {self.robot})")
                self.key = load_private_key(p["robot_key"], "parameter robot_key:")
                self.key_id = key_id(public_hex(self.key))
                self.base_frame = p["base_frame"]
                # this robot's own limits (metres): a bundle asking more is refused, goals never exceed them
                self.limits = Limits(max_step=p["max_step"], max_arena=p["max_arena"])
                trusted = p["trusted_keys"]  # Ed25519 public keys (hex) of signers
                self.slot = PolicySlot(self.robot, p["rover_index"], OnnxPolicy, store=Path(p["bundle_dir"]) if
                                       p["bundle_dir"] else None, trusted_keys=trusted, limits=self.limits)
                restored = self.slot.restore()
            except (ValueError, SignatureError, StoreError) as e:
                raise refuse(self, f"dr_policy: {e}") from None
            log = self.get_logger()
            warning, info = log_lines(log)
            self.warn, self.again = Throttled(warning), Throttled(info, what="answered")
            self.odd_sensors = Throttled(warning, what="dropped")
            self.create_timer(1.0, self.flush_logs)  # a flood's last count is written too
            if not trusted:
                log.warning("no trusted_keys: every bundle will be refused")
            if not p["bundle_dir"]:
                log.warning("no bundle_dir: an accepted bundle is not stored, so it is gone after a restart, and so "
                            "is the version floor that refuses older bundles")
            if restored is not None and restored.state == "rejected":
                log.warning(restored.reason)
            self.pose = None
            load = topics.scoped(self.robot, topics.LOAD_BUNDLE)
            self.create_service(wire.LoadBundle, load, self.on_load, qos_profile=service_qos())
            self.create_service(wire.Status, topics.scoped(self.robot, topics.STATUS), self.on_status,
                                qos_profile=service_qos())
            self.create_subscription(Odometry, topics.ODOM, self.on_odom, 10)
            self.create_subscription(Float32MultiArray, topics.SENSORS, self.on_sensors, 10)
            self.nav = ActionClient(self, NavigateToPose, topics.NAVIGATE)
            running = self.slot.running
            now = (f"running the stored bundle version {running['version']} ({running['sha256'][:12]}, since "
                   f"{running['since']})" if running else "no policy yet")
            log.info(f"ready: robot {self.robot}, rover {p['rover_index']}, max_step {self.limits.max_step} m, "
                     f"key {self.key_id}; {now}; bundles on {load}")

        def answer(self, nonce: str, state: str, outcome=None) -> str:
            fields = {"bundle_id": outcome.bundle_id, "reason": outcome.reason, "version": outcome.version} \
                if outcome else {}
            return seal(Answer(robot=self.robot, nonce=clean_nonce(nonce), state=state, **fields,
                               **self.slot.report(), at=utc_now(), key_id=self.key_id), self.key)

        def on_load(self, request, response):
            nonce = wire.load_nonce(request)
            try:
                outcome = self.slot.offer(wire.load_archive(request))
            except wire.WireError as e:
                outcome = self.slot.refuse("", str(e))
            if outcome.reason == "already running":  # anyone holding the archive can send it again and again
                self.again(f"bundle {outcome.bundle_id[:12]} version {outcome.version}: already running")
            elif outcome.state == "accepted":
                self.get_logger().info(f"bundle {outcome.bundle_id[:12]} version {outcome.version}: accepted")
            else:
                self.warn(f"bundle {outcome.bundle_id[:12] or '-'}: rejected: {outcome.reason}")
            return wire.load_response(self.answer(nonce, outcome.state, outcome), outcome.state == "accepted")

        def flush_logs(self):
            for log in (self.warn, self.again, self.odd_sensors):
                log.flush()

        def on_status(self, request, response):
            return wire.status_response(self.answer(wire.read_status_request(request), "report"))

        def on_odom(self, msg):
            self.pose = pose_from_odometry(msg)

        def on_sensors(self, msg):
            policy, manifest = self.slot.active()
            if policy is None or self.pose is None:
                return
            if len(msg.data) != len(self.slot.sensor_layout):  # any node can publish here: drop, do not crash
                self.odd_sensors(f"a sensor message of {len(msg.data)} values dropped (the policy reads "
                                 f"{len(self.slot.sensor_layout)})")
                return
            action = manifest["action"]
            step = min(self.limits.max_step, action["move_limit"] * action["metres_per_unit"])
            planner = GoalPlanner(action["metres_per_unit"], step, action["arena_metres"])
            goal_xy = planner.goal(policy.displacement(list(msg.data)), *self.pose)
            if goal_xy is None:  # a non-finite sensor, action or pose: no goal this step
                self.get_logger().warning("non-finite policy output or pose; no goal sent", throttle_duration_sec=10.0)
                return
            bx, by, yaw = goal_xy
            goal = NavigateToPose.Goal()
            goal.pose.header.frame_id = self.base_frame
            goal.pose.header.stamp = self.get_clock().now().to_msg()
            goal.pose.pose.position.x, goal.pose.pose.position.y = bx, by
            o = goal.pose.pose.orientation
            o.x, o.y, o.z, o.w = quaternion_from_yaw(yaw)
            self.nav.send_goal_async(goal)

    spin(PolicyNode, args)


if __name__ == "__main__":
    main()
