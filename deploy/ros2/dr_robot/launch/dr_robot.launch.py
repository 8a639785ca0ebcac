"""Launch the policy node of one robot (namespace ``robot``) and, with ``hub:=true``,
the quadrant-sensor hub, both with ``config/params.yaml`` (or ``params:=<file>``)."""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory("dr_robot"), "config", "params.yaml")
    params = LaunchConfiguration("params")
    return LaunchDescription([
        DeclareLaunchArgument("robot", default_value="robot1", description="robot namespace"),
        DeclareLaunchArgument("params", default_value=default_params),
        DeclareLaunchArgument("hub", default_value="false", description="also run the quadrant-sensor hub"),
        Node(package="dr_robot", executable="policy_node", name="dr_policy",
             namespace=LaunchConfiguration("robot"), parameters=[params], output="screen"),
        Node(package="dr_robot", executable="hub_node", name="dr_quadrant_hub", parameters=[params],
             condition=IfCondition(LaunchConfiguration("hub")), output="screen"),
    ])
