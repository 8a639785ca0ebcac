<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dr_robot</name>
  <version>0.1.0</version>
  <description>Runs a difference-rewards rover policy bundle (ONNX) on a robot: quadrant-sensor hub, policy node sending Nav2 NavigateToPose goals, bundle verification and hot swap.</description>
  <maintainer email="maintainers@difference-rewards.invalid">difference-rewards maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>nav2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <!-- onnxruntime comes from pip; see deploy/README.md. No torch, no difference-rewards. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
