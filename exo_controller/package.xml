<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_controller</name>
  <version>0.1.0</version>
  <description>Control laws (VSDH, PD+gravity, computed torque, position streaming), virtual spring-damper, HTF smoothing, cable tension allocation and joint reaction forces; the joint_controller and cable_allocator nodes and the offline bag_replay tool.</description>
  <maintainer email="exo-suite@example.org">exo suite team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_msgs_py</exec_depend>
  <exec_depend>exo_description</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <!-- osqp, clarabel and canopen have no rosdep key in ros/rosdistro (checked rosdep/python.yaml, 2026-08);
       they come from requirements.txt (pip). numba (compiled kernels of the delay predictor and
       the nearest-tensions solver) also comes from requirements.txt, pinned to the version the
       kernels are tested with. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
