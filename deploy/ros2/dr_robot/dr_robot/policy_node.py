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
from .bundle import Limits, PolicySlot
from .signing import SignatureError
from .policy import GoalPlanner, OnnxPolicy, quaternion_from_yaw
from .ros import latched_qos, pose_from_odometry, spin


def main(args=None) -> None:
    from rclpy.action import ActionClient  # rclpy first: without ROS 2 this is the import that fails
    from rclpy.node import Node
    from nav2_msgs.action import NavigateToPose
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float32MultiArray, String, UInt8MultiArray

    class PolicyNode(Node):
        def __init__(self):
            super().__init__("dr_policy")
            p = lambda name, default: self.declare_parameter(name, default).value  # noqa: E731
            self.robot = p("robot", self.get_namespace().strip("/") or "robot")
            self.base_frame = p("base_frame", "base_link")
            # this robot's own limits (metres): a bundle asking more is refused, goals never exceed them
            try:
                self.limits = Limits(max_step=p("max_step", 1.0), max_arena=p("max_arena", 50.0))
            except ValueError as e:
                raise SystemExit(f"dr_policy: {e}") from None
            store = p("bundle_dir", "")
            trusted = [k for k in p("trusted_keys", [""]) if k]  # Ed25519 public keys (hex) of signers
            try:
                self.slot = PolicySlot(self.robot, p("rover_index", 0), OnnxPolicy,
                                       store=Path(store) if store else None, trusted_keys=trusted, limits=self.limits)
            except SignatureError as e:
                raise SystemExit(f"dr_policy: trusted_keys: {e}") from None
            if not trusted:
                self.get_logger().warn("no trusted_keys: every bundle will be refused")
            self.pose = None
            self.status = self.create_publisher(String, topics.STATUS, latched_qos())
            self.create_subscription(UInt8MultiArray, topics.BUNDLE, self.on_bundle, latched_qos())
            self.create_subscription(Odometry, topics.ODOM, self.on_odom, 10)
            self.create_subscription(Float32MultiArray, topics.SENSORS, self.on_sensors, 10)
            self.nav = ActionClient(self, NavigateToPose, topics.NAVIGATE)

        def on_bundle(self, msg):
            status = self.slot.offer(bytes(msg.data))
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
                self.get_logger().warn("non-finite policy output or pose; no goal sent")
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
