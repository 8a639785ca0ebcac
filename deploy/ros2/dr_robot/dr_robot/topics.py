"""Topic names, message types and QoS shared by the workstation and the robots.

Standard ROS 2 types only, so no interface package has to be built: the bundle is a
zip archive in ``std_msgs/msg/UInt8MultiArray``, the status a JSON document in
``std_msgs/msg/String``, the sensors ``std_msgs/msg/Float32MultiArray``.
"""
import re

BUNDLE = "dr_policy/bundle"  # workstation -> robot, reliable + transient local
STATUS = "dr_policy/status"  # robot -> workstation, reliable + transient local
SENSORS = "quadrant_sensors"  # hub -> robot, 8 values in the bundle's observation order
ODOM = "odom"  # nav_msgs/msg/Odometry of each robot, in the map frame
POIS = "/dr_pois"  # geometry_msgs/msg/PoseArray of POIs/people in the map frame
NAVIGATE = "navigate_to_pose"  # nav2_msgs/action/NavigateToPose

BUNDLE_TYPE = "std_msgs/msg/UInt8MultiArray"
STATUS_TYPE = "std_msgs/msg/String"
SENSORS_TYPE = "std_msgs/msg/Float32MultiArray"


ROBOT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
MAX_NAME = 200  # characters: DDS topic names stop at 247, and /<robot>/dr_policy/status needs room


def check_robot(name: str) -> str:
    """A robot's name is its ROS 2 namespace; raise ValueError naming what is wrong."""
    name = str(name).strip().strip("/")
    if not ROBOT_NAME.fullmatch(name) or len(name) > MAX_NAME:
        raise ValueError(f"robot {name!r}: a robot is its ROS 2 namespace: letters, digits and _, not starting "
                         f"with a digit, parts joined by /, at most {MAX_NAME} characters")
    return name


def scoped(robot: str, topic: str) -> str:
    """``/<robot>/<topic>`` (a topic starting with ``/`` is global)."""
    return topic if topic.startswith("/") else f"/{robot.strip('/')}/{topic}"
