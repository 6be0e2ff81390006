<?xml version="1.0"?>
<package format="3">
  <name>cartesio_msgs</name>
  <version>0.1.0</version>
  <description>
    cartesio's ROS 2 interfaces: controller state, task properties, the reach action and
    the services of the auto-generated Cartesian API (names after CartesI/O's).
  </description>
  <maintainer email="cartesio@example.invalid">cartesio</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
