<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ground_station</name>
  <version>0.1.0</version>
  <description>The formation ground station: the formation command line, flight recording and
    replay, reports, run scripts and team configs.</description>
  <maintainer email="formation@example.com">Formation ground station team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>formation_msgs</exec_depend>
  <exec_depend>formation_core</exec_depend>
  <exec_depend>pattern_server</exec_depend>
  <exec_depend>orca_planner</exec_depend>
  <exec_depend>spline_smoother</exec_depend>
  <exec_depend>rpt_controller</exec_depend>
  <exec_depend>mavlink_bridge</exec_depend>
  <exec_depend>flight_sim</exec_depend>
  <exec_depend>formation_testing</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- from PyPI (requirements.txt), no rosdep keys: rosbags, mcap, mcap-ros2-support -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
