<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_core</name>
  <version>0.1.0</version>
  <description>Shared pieces of the formation ground station: vehicle, limit and
    room types, input validation, the cylinder separation rule, the team config, B-spline
    evaluation, the plan file, topic names and message conversions (all rclpy-free), and the
    nodes' rclpy side (QoS profiles, parameter descriptors, main).</description>
  <maintainer email="formation@example.com">Formation ground station team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>formation_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
