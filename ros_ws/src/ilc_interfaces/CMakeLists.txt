cmake_minimum_required(VERSION 3.8)
project(ilc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Signal.msg"
  "msg/LockstepHealth.msg"
  "msg/TrialData.msg"
  "msg/Feedforward.msg"
  "msg/LearnerStatus.msg"
  "msg/LffcParameters.msg"
  "msg/TrialStart.msg"
  "msg/JtcLearnerStatus.msg"
  "msg/CommandTiming.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
