<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_hardware</name>
  <version>0.1.0</version>
  <description>CiA-402 state machine, EPOS4 drive mapping and unit conversion, CAN bridge (python-can + canopen), an EPOS4 emulator and the physics sim loopback; the hardware_bridge node.</description>
  <maintainer email="exo-suite@example.org">exo suite team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_msgs_py</exec_depend>
  <exec_depend>exo_description</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <!-- osqp and canopen have no rosdep key in ros/rosdistro (checked rosdep/python.yaml, 2026-08);
       they come from requirements.txt (pip). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
