<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vpr_msgs</name>
  <version>0.1.0</version>
  <description>Interfaces of the VPR ensemble (Ballot, PlaceMatch, GroundTruth, ReferenceImage) and vpr_msgs_py: ROS-free helpers (ballots, bags, images, parameter tables, status names), and in vpr_msgs_py.ros the rclpy glue the vpr nodes share.</description>
  <maintainer email="vpr-ensemble@example.org">vpr-ensemble developers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <!-- What the vpr_msgs_py helpers import (tests/test_package_manifests.py checks the list) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- rosbags (bag I/O without rosbag2) is on PyPI only: a pip key, so `rosdep install` pip-installs it -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
