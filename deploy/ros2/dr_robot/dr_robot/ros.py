"""What the rclpy nodes (the robot's two, the workstation's push and status) share: the
services' QoS, parameters, reading a pose from odometry, rate-limited warnings, and
running a node until Ctrl-C."""
from __future__ import annotations

import signal
import time

from .policy import yaw_from_quaternion

SERVICE_DEPTH = 100  # requests queued per service: a burst of junk does not push a real one out


def service_qos():
    """Reliable, volatile, a deep queue (ROS 2's services default keeps 10)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=SERVICE_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def log_lines(logger):
    """``logger``'s warning and info as two functions, each calling it from a line of its
    own: rclpy ties each line of code that logs to one severity, and one line logging at
    two (a Throttled warning, then a Throttled info) raises "Logger severity cannot be
    changed between calls" inside the node's callback."""
    def warning(text: str) -> None: logger.warning(text)  # noqa: E704
    def info(text: str) -> None: logger.info(text)  # noqa: E704
    return warning, info


class Throttled:
    """Lines at most one per ``every`` seconds; the ones held back are counted in the
    next (or by ``flush``, called on a timer), so a flood of junk requests does not
    flood the robot's log and its last count is not lost."""

    def __init__(self, write, every: float = 1.0, clock=time.monotonic, what: str = "refused"):
        self.write, self.every, self.clock, self.what = write, every, clock, what
        self.last, self.held = -float("inf"), 0

    def __call__(self, line: str) -> None:
        now = self.clock()
        if now - self.last < self.every:
            self.held += 1
            return
        self.write(line + self._more(now))
        self.last, self.held = now, 0

    def flush(self) -> None:
        now = self.clock()
        if self.held and now - self.last >= self.every:
            self.write(f"{self.held} more {self.what} in the last {now - self.last:.0f} s")
            self.last, self.held = now, 0

    def _more(self, now: float) -> str:
        return f" (and {self.held} more {self.what} in the last {now - self.last:.0f} s)" if self.held else ""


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


def _ignore(signum, frame):
    pass


def quiet_python_handlers() -> None:
    """Before ``rclpy.init``: Python's own SIGINT/SIGTERM handlers do nothing, so
    rclpy's handlers (installed by init, chaining to these) shut the context down and
    ``spin`` returns, and no KeyboardInterrupt is raised in the middle of an rclpy call
    (seen: one inside an action client's take, which rclpy turned into a TypeError)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _ignore)


def spin(make_node, args=None) -> None:
    """rclpy.init, spin the node ``make_node()`` builds until shutdown, clean up.

    Ctrl-C / SIGINT / SIGTERM end it quietly: rclpy's signal handler shuts the
    context down, which ``spin`` reports as ``ExternalShutdownException``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    quiet_python_handlers()
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the node was being built: end as quietly
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
