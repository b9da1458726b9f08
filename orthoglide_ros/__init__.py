"""orthoglide_ros: ROS 2 controller for the Orthoglide parallel kinematic machine tool."""
