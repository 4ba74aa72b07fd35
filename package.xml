<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>manip_planner</name>
  <version>0.1.0</version>
  <description>Singularity-aware Gaussian-process trajectory planner for robot arms (GTSAM factor graph, iSAM2 replanning).</description>
  <maintainer email="maintainers@manip-planner.dev">manip_planner maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- Every key below is a rosdep key of ROS 2 Jazzy (a package of the distribution or a
       rule of rosdep/base.yaml / python.yaml; "-pip" rules install from PyPI). Imports
       without a rosdep rule (gtsam, mcap, example-robot-data; roboticstoolbox-python for
       the tests) are listed in requirements.txt / requirements-dev.txt: see the README. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>manip_planner_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>coal</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python-fcl-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>action_msgs</test_depend>
  <test_depend>lifecycle_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
