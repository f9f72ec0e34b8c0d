<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>herding_ros</name>
  <version>0.1.0</version>
  <description>
    Noncooperative herding with control barrier functions (Grover et al.): dog robots keep a
    flock of sheep agents out of protected zones, or inside a pen, by solving a CBF quadratic
    program every control tick. Nodes for Khepera IV robots tracked by Vicon, a mock motion
    capture system, a sheep simulator, an in-process arena simulation and a Monte Carlo study.
  </description>
  <maintainer email="maintainers@herding-ros.org">herding_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- casadi and proxsuite are not in rosdep's base keys on every platform: pip installs them
       (see README, "Building with colcon on a ROS Jazzy install"). -->
  <exec_depend>python3-casadi-pip</exec_depend>
  <exec_depend>python3-proxsuite-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
