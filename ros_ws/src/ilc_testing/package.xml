<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ilc_testing</name>
  <version>0.1.0</version>
  <description>Test helpers shared by the tests of the ilc-motion packages (pytest set-up, law test helpers).</description>
  <maintainer email="dev@ilc-motion.invalid">ilc-motion developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pytest</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
