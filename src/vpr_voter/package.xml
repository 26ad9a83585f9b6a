<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vpr_voter</name>
  <version>0.1.0</version>
  <description>The voter node of the VPR ensemble: synchronises each frame's ballots and applies a voting rule; also the bag player, launcher, importer and offline evaluator.</description>
  <maintainer email="vpr-ensemble@example.org">vpr-ensemble developers</maintainer>
  <license>MIT</license>

  <!-- What the package imports (tests/test_package_manifests.py checks the list) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>vpr_msgs</exec_depend>
  <!-- the evaluator and the importers run the techniques in-process -->
  <exec_depend>vpr_technique_nodes</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- the evaluator learns the calibrated-confidence map with it (the voter only reads the map) -->
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- rosbags (robot bags without rosbag2) is on PyPI only: a pip key, so `rosdep install` pip-installs it -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- markdown-it-py (report.html) has no rosdep key yet: pip install markdown-it-py (Debian, Ubuntu: python3-markdown-it) -->
  <!-- launch/ensemble.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
