cmake_minimum_required(VERSION 3.8)
project(ilc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# The C++ type supports (rosidl_generator_cpp, typesupport_cpp, fastrtps_cpp,
# introspection_cpp) serve C++ nodes only: rclcpp, and what is built on it (ros2 bag
# record's generic subscriptions, foxglove_bridge). rclpy needs the C ones alone.
# Without rclcpp in the underlay (the PyPI ROS wheels of scripts/setup_venv.sh) nothing
# can load them, and they are ~40 % of this package's build: leave them out there.
# With rclcpp (a standard apt install of Jazzy) they are built, as by default.
find_package(rclcpp QUIET)
if(rclcpp_FOUND)
  set(_ilc_cpp_default ON)
else()
  set(_ilc_cpp_default OFF)
endif()
option(ILC_INTERFACES_CPP "generate the C++ type supports (needs rclcpp to be of use)"
       ${_ilc_cpp_default})
if(NOT ILC_INTERFACES_CPP)
  message(STATUS "ilc_interfaces: C type supports only, for rclpy (ILC_INTERFACES_CPP=OFF: "
                 "no rclcpp found, or chosen; -DILC_INTERFACES_CPP=ON builds the C++ ones)")
  # find_package(std_msgs) registered every generator its messages were built with;
  # drop the C++ ones from rosidl's extension point before it runs.
  list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
       "^rosidl_(generator|typesupport|typesupport_fastrtps|typesupport_introspection)_cpp:")
endif()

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
  "msg/SampleBatch.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
