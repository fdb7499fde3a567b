cmake_minimum_required(VERSION 3.8)
project(brake_squeal_msgs)

# Plain ament_cmake interface package: builds unchanged with colcon in a
# regular ROS 2 Jazzy workspace. Workarounds for the PyPI ROS wheels live in
# ../cmake/fix_wheel_includes.cmake and are injected only by scripts/build_msgs
# (via -DCMAKE_PROJECT_INCLUDE), never from here.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VibrationState.msg"
  "msg/SquealRisk.msg"
  "msg/MeasuredNoise.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()
