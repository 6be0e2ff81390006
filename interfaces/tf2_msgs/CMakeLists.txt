# tf2_msgs, rebuilt from the definitions of ros2/geometry2 (not published as a wheel).
# The definitions are unchanged, so the type hashes equal the upstream package's and
# /tf published with this build is the standard tf2_msgs/msg/TFMessage.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "srv/LookupTransform.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_package()
