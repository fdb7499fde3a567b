<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>brake_squeal</name>
  <version>0.1.0</version>
  <description>Real-time simulation node of a fitted 2-DoF minimal model of disc-brake squeal:
    complex eigenvalue analysis, parameter determination, transient simulation with
    negative-slope friction, squeal-risk flag, diagnostics and MCAP recording.</description>
  <maintainer email="brake-squeal@example.com">brake_squeal developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>brake_squeal_msgs</exec_depend>
  <exec_depend>audio_common_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
