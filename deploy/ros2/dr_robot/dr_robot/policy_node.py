"""rclpy node: run the active bundle's policy and send each step to Nav2.

Subscribes ``quadrant_sensors`` (from the hub) and ``odom``; for each sensor vector
sends a ``NavigateToPose`` goal in ``base_frame`` (a new one replaces the last);
takes bundles on ``dr_policy/bundle`` and answers on ``dr_policy/status``. All the
decisions are in :class:`~dr_robot.bundle.PolicySlot` and
:class:`~dr_robot.policy.GoalPlanner`; this file only moves messages.
"""
from __future__ import annotations

from pathlib import Path

from . import topics
from .bundle import MAX_ARCHIVE, Limits, PolicySlot, Status, sha256
from .signing import SignatureError
from .policy import GoalPlanner, OnnxPolicy, quaternion_from_yaw
from .ros import latched_qos, pose_from_odometry, read_parameters, refuse, spin


def main(args=None) -> None:
    from rclpy.action import ActionClient  # rclpy first: without ROS 2 this is the import that fails
    from rclpy.node import Node
    from nav2_msgs.action import NavigateToPose
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float32MultiArray, String, UInt8MultiArray

    class PolicyNode(Node):
        def __init__(self):
            super().__init__("dr_policy")
            try:
                p = read_parameters(self, {"robot": self.get_namespace().strip("/") or "robot", "rover_index": 0,
                                           "base_frame": "base_link", "max_step": 1.0, "max_arena": 50.0,
                                           "bundle_dir": "", "trusted_keys": [""]})
                self.robot = topics.check_robot(p["robot"])
                if p["rover_index"] < 0:
                    raise ValueError(f"parameter rover_index: must be >= 0, got {p['rover_index']}")
                self.base_frame = p["base_frame"]
                # this robot's own limits (metres): a bundle asking more is refused, goals never exceed them
                self.limits = Limits(max_step=p["max_step"], max_arena=p["max_arena"])
                trusted = p["trusted_keys"]  # Ed25519 public keys (hex) of signers
                self.slot = PolicySlot(self.robot, p["rover_index"], OnnxPolicy, store=Path(p["bundle_dir"]) if
                                       p["bundle_dir"] else None, trusted_keys=trusted, limits=self.limits)
            except (ValueError, SignatureError) as e:
                raise refuse(self, f"dr_policy: {e}") from None
            if not trusted:
                self.get_logger().warning("no trusted_keys: every bundle will be refused")
            self.pose = None
            self.status = self.create_publisher(String, topics.STATUS, latched_qos())
            # raw: the message's size is checked before rclpy builds it, so a huge one costs one copy
            self.create_subscription(UInt8MultiArray, topics.BUNDLE, self.on_bundle, latched_qos(), raw=True)
            self.create_subscription(Odometry, topics.ODOM, self.on_odom, 10)
            self.create_subscription(Float32MultiArray, topics.SENSORS, self.on_sensors, 10)
            self.nav = ActionClient(self, NavigateToPose, topics.NAVIGATE)
            self.get_logger().info(f"ready: robot {self.robot}, rover {p['rover_index']}, max_step "
                                   f"{self.limits.max_step} m; waiting for a bundle on "
                                   f"{self.resolve_topic_name(topics.BUNDLE)}")

        def on_bundle(self, raw: bytes):
            if len(raw) > MAX_ARCHIVE + 4096:  # the CDR header and layout take a few bytes more
                status = Status(self.robot, sha256(raw), "rejected",
                                f"a {len(raw)}-byte message, over the {MAX_ARCHIVE}-byte bound of an archive")
            else:
                status = self.slot.offer(bytes(deserialize_message(raw, UInt8MultiArray).data))
            self.get_logger().info(f"bundle {status.bundle_id[:12]}: {status.state} {status.reason}")
            self.status.publish(String(data=status.to_json()))

        def on_odom(self, msg):
            self.pose = pose_from_odometry(msg)

        def on_sensors(self, msg):
            policy, manifest = self.slot.active()
            if policy is None or self.pose is None:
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
