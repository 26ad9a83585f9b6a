cmake_minimum_required(VERSION 3.16)
project(vpr_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Ballot.msg"
  "msg/PlaceMatch.msg"
  "msg/GroundTruth.msg"
  "msg/ReferenceImage.msg"
  DEPENDENCIES std_msgs sensor_msgs geometry_msgs
)

# The ROS-free helpers (typestore, numpy conversions, validation) ship beside the generated types.
ament_python_install_package(vpr_msgs_py)
install(DIRECTORY msg DESTINATION share/${PROJECT_NAME})

ament_export_dependencies(rosidl_default_runtime)
ament_package()
