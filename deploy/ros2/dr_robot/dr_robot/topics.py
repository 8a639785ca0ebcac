"""Topic and service names and types shared by the workstation and the robots.

Standard ROS 2 types only, so no interface package has to be built on the workstation
or the robot: the two services of a robot use ``rcl_interfaces`` types (their fields,
in ``wire``), the sensors ``std_msgs/msg/Float32MultiArray``.
"""
import re

LOAD_BUNDLE = "dr_policy/load_bundle"  # service on each robot: a bundle in, the robot's signed answer out
STATUS = "dr_policy/status"  # service on each robot: a nonce in, its signed report out
SENSORS = "quadrant_sensors"  # hub -> robot, 8 values in the bundle's observation order
ODOM = "odom"  # nav_msgs/msg/Odometry of each robot, in the map frame
POIS = "/dr_pois"  # geometry_msgs/msg/PoseArray of POIs/people in the map frame
NAVIGATE = "navigate_to_pose"  # nav2_msgs/action/NavigateToPose

LOAD_BUNDLE_TYPE = "rcl_interfaces/srv/SetParametersAtomically"
STATUS_TYPE = "rcl_interfaces/srv/GetParameters"
SENSORS_TYPE = "std_msgs/msg/Float32MultiArray"


ROBOT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
MAX_NAME = 200  # characters: DDS topic names stop at 247, and /<robot>/dr_policy/load_bundle needs room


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
