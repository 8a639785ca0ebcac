<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nav2_msgs</name>
  <version>1.5.0</version>
  <description>NavigateToPose only, from Nav2's nav2_msgs (for tests and simulation without Nav2 installed).
    action/NavigateToPose.action is Nav2's own file, unchanged, from ros-navigation/navigation2
    commit a3a97043ee93d92fe8d70ec56d183933169beb1c (Apache-2.0).</description>
  <maintainer email="dev@difference-rewards.invalid">difference-rewards</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
