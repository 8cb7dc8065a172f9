<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_drivers</name>
  <version>0.1.0</version>
  <description>Hardware drivers of the exoskeleton: Maxon EPOS4 joint drives over CANopen CiA 402 (python-can, canopen) and the FSR/IMU footplates.</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>exo_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-canopen</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
