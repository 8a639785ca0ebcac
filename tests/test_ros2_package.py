"""The ROS 2 package deploy/ros2/dr_robot as files: manifest, colcon build, launch and parameters
(its nodes run under real rclpy in test_ros2.py)."""
import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

PKG = Path(__file__).resolve().parents[1] / "deploy" / "ros2" / "dr_robot"


def test_package_xml_is_a_valid_format3_ament_python_package():
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(PKG))
    pkg.validate()  # raises on a malformed manifest
    assert pkg.name == "dr_robot" and pkg.package_format == 3 and pkg.get_build_type() == "ament_python"
    deps = {d.name for d in pkg.exec_depends}
    assert {"rclpy", "std_msgs", "nav_msgs", "geometry_msgs", "nav2_msgs", "launch_ros"} <= deps


@pytest.mark.slow
def test_colcon_build_installs_nodes_launch_and_parameter_files(tmp_path):
    colcon = shutil.which("colcon") or str(Path(sys.executable).parent / "colcon")
    proc = subprocess.run([colcon, "build", "--base-paths", str(PKG), "--build-base", str(tmp_path / "build"),
                           "--install-base", str(tmp_path / "install")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    share = tmp_path / "install" / "dr_robot" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "dr_robot").exists()
    assert (share / "dr_robot" / "launch" / "dr_robot.launch.py").exists()
    assert (share / "dr_robot" / "config" / "params.yaml").exists()
    assert (share / "dr_robot" / "package.xml").exists()
    lib = tmp_path / "install" / "dr_robot" / "lib" / "dr_robot"
    assert {p.name for p in lib.iterdir()} >= {"policy_node", "hub_node"}


def test_node_modules_are_thin_wrappers_over_the_tested_logic():
    from dr_robot import hub, hub_node, policy, policy_node, slot

    assert policy_node.PolicySlot is slot.PolicySlot and policy_node.OnnxPolicy is policy.OnnxPolicy
    assert policy_node.GoalPlanner is policy.GoalPlanner and hub_node.QuadrantHub is hub.QuadrantHub


def test_launch_and_parameters_name_what_setup_py_installs():
    setup = (PKG / "setup.py").read_text()
    launch = ast.parse((PKG / "launch" / "dr_robot.launch.py").read_text())
    executables = {kw.value.value for node in ast.walk(launch) if isinstance(node, ast.Call)
                   for kw in node.keywords if kw.arg == "executable"}
    assert executables == {"policy_node", "hub_node"}
    for exe in executables:
        assert f"{exe} = dr_robot.{exe}:main" in setup
    params = yaml.safe_load((PKG / "config" / "params.yaml").read_text())
    robots = params["/dr_quadrant_hub"]["ros__parameters"]["robots"]
    slots = [params[f"/{r}/dr_policy"]["ros__parameters"]["rover_index"] for r in robots]
    assert slots == list(range(len(robots)))  # every robot plays its own rover of the team
