"""What the rclpy nodes (the robot's two, the workstation's push) share: the latched
QoS, reading a pose from odometry, and running a node until Ctrl-C."""
from __future__ import annotations

from .policy import yaw_from_quaternion


def latched_qos():
    """ROS 2's 'latched' profile: reliable, transient local, keep last 1, so a
    subscriber that starts late still gets the last message."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def read_parameters(node, defaults: dict) -> dict:
    """Declare and read ``node``'s parameters, each converted to its default's type
    (an integer for a float is fine; a list of strings may be given empty); raise
    ValueError naming the parameter and what it got."""
    import math

    from rcl_interfaces.msg import ParameterDescriptor

    out = {}
    for name, default in defaults.items():
        value = node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
        try:
            if isinstance(default, bool):
                ok = isinstance(value, bool)
            elif isinstance(default, float):
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                value = float(value) if ok else value
            elif isinstance(default, int):
                ok = isinstance(value, int) and not isinstance(value, bool)
            elif isinstance(default, list):
                value = [] if value is None else value
                ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
                value = [v for v in value if v] if ok else value
            else:
                ok = isinstance(value, str)
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"parameter {name}: expected {type(default).__name__}"
                             f"{' (finite)' if isinstance(default, float) else ''}"
                             f"{' of strings' if isinstance(default, list) else ''}, got {value!r}")
        out[name] = value
    return out


def pose_from_odometry(msg) -> tuple[float, float, float]:
    """(x, y, yaw) of a ``nav_msgs/msg/Odometry`` in its frame."""
    q, t = msg.pose.pose.orientation, msg.pose.pose.position
    return t.x, t.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)


def refuse(node, message: str):
    """End a node refused while it is being built: its rcl handles are destroyed now,
    before ``spin`` shuts the context down (a half-built node left to the garbage
    collector could outlive the context, and a node exited -11 with nothing printed),
    then SystemExit with ``message`` as the one line printed."""
    node.destroy_node()
    return SystemExit(message)


def spin(make_node, args=None) -> None:
    """rclpy.init, spin the node ``make_node()`` builds until shutdown, clean up.

    Ctrl-C / SIGINT / SIGTERM end it quietly: rclpy's signal handler shuts the
    context down, which ``spin`` reports as ``ExternalShutdownException``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
