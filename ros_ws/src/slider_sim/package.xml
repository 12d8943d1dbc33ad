<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slider_sim</name>
  <version>0.1.0</version>
  <description>Lockstep simulation of the belt-driven slider (paper eq. 1-4, Table 1).</description>
  <maintainer email="dev@ilc-motion.invalid">ilc-motion developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ilc_motion_common</exec_depend>
  <exec_depend>ilc_model</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ilc_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ilc_testing</test_depend>
  <test_depend>ilc_controller</test_depend>
  <test_depend>trajectory_server</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
