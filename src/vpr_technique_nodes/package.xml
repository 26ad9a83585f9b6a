<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vpr_technique_nodes</name>
  <version>0.1.0</version>
  <description>One rclpy node per VPR technique (hog, cohog, sad, precomputed, alexnet, netvlad) publishing top-K ballots.</description>
  <maintainer email="vpr-ensemble@example.org">vpr-ensemble developers</maintainer>
  <license>MIT</license>

  <!-- What the package imports (tests/test_package_manifests.py checks the list) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>vpr_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the compact descriptors' PCA (scipy.linalg.eigh); a map bag's metadata (rosbags) -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- reads Caffe weights (vpr-weights, for the CNN techniques) -->
  <exec_depend>python3-protobuf</exec_depend>
  <!-- torch, for the alexnet and netvlad techniques only, is optional (the `cnn` extra: pip install torch,
       its CPU build). rosdep's python3-torch has no Ubuntu 24.04 package, so it would stop `rosdep install`
       on Jazzy, and python3-pytorch-pip installs PyPI's multi-GB CUDA build. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
