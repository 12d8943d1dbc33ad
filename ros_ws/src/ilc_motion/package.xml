<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_motion</name>
  <version>0.1.0</version>
  <description>The experiment side of ilc-motion: the orchestrator, recorder, report, replay, offline learning and design tools.</description>
  <maintainer email="dev@ilc-motion.invalid">ilc-motion developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ilc_interfaces</exec_depend>
  <exec_depend>ilc_motion_common</exec_depend>
  <exec_depend>ilc_model</exec_depend>
  <exec_depend>ilc_controller</exec_depend>
  <exec_depend>slider_sim</exec_depend>
  <exec_depend>trajectory_server</exec_depend>
  <exec_depend>ilc_composition</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rich</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ilc_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
