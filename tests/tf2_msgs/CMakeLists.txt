cmake_minimum_required(VERSION 3.10)
project(tf2_msgs)

# Only tf2_msgs/msg/TFMessage of ros2/geometry2 (jazzy branch, tf2_msgs
# 0.36.4): there is no tf2_msgs wheel on PyPI. Same type name and
# definition, so the same RIHS01 type hash as the real package.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
