<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_model</name>
  <version>0.1.0</version>
  <description>Plant and closed-loop models of ilc-motion (no rclpy): the slider and a user's model files, discretisation, interconnection, lifted maps and simulation.</description>
  <maintainer email="dev@ilc-motion.invalid">ilc-motion developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- python-control: not packaged for Jazzy; pip install control (requirements-tools.txt) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>ilc_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
