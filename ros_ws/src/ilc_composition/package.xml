<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_composition</name>
  <version>0.1.0</version>
  <description>Composed lockstep host: slider_sim and pd_controller as two nodes in one process, on one executor.</description>
  <maintainer email="dev@ilc-motion.invalid">ilc-motion developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ilc_motion_common</exec_depend>
  <exec_depend>slider_sim</exec_depend>
  <exec_depend>ilc_controller</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ilc_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
