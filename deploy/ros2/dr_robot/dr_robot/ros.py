"""What both rclpy nodes share: reading a pose from odometry, and running a node."""
from __future__ import annotations

from .policy import yaw_from_quaternion


def pose_from_odometry(msg) -> tuple[float, float, float]:
    """(x, y, yaw) of a ``nav_msgs/msg/Odometry`` in its frame."""
    q, t = msg.pose.pose.orientation, msg.pose.pose.position
    return t.x, t.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)


def spin(make_node, args=None) -> None:
    """rclpy.init, spin the node ``make_node()`` builds until shutdown, clean up."""
    import rclpy

    rclpy.init(args=args)
    node = make_node()
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()
