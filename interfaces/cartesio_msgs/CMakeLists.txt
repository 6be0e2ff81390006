# cartesio's own ROS 2 interfaces, built into the venv by scripts/setup_ros.sh (no colcon).
cmake_minimum_required(VERSION 3.16)
project(cartesio_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TaskState.msg"
  "msg/State.msg"
  "msg/Heartbeat.msg"
  "msg/TaskError.msg"
  "msg/TaskProperties.msg"
  "msg/Command.msg"
  "msg/RobotState.msg"
  "msg/LoopTiming.msg"
  "msg/BehaviorTransition.msg"
  "msg/ContactForces.msg"
  "srv/GetTaskList.srv"
  "srv/GetTaskProperties.srv"
  "srv/LoadController.srv"
  "srv/SetBaseLink.srv"
  "srv/SetControlMode.srv"
  "srv/Command.srv"
  "action/Reach.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_package()
