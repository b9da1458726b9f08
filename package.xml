<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>orthoglide_ros</name>
  <version>0.1.0</version>
  <description>
    ROS 2 controller for the Orthoglide 3-axis parallel kinematic machine tool:
    kinematics after Wenger and Chablat, jerk-limited planning that respects the
    actuator limits everywhere in the workspace, a singularity and velocity-amplification
    guard, a simulated servo driver, and rosbag2-compatible MCAP recording and checks.
  </description>
  <maintainer email="dev@orthoglide-ros.invalid">orthoglide_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip-only dependencies (no rosdep keys): ruckig, mcap, mcap-ros2-support.
       Install them with `pip install -c constraints.txt ruckig mcap mcap-ros2-support`. -->

  <test_depend>python3-pytest</test_depend>
  <!-- pip-only test dependencies: hypothesis, rosbags (independent bag reader). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
