"""Thin ROS 2 node shells: parameters, topics, services and timers around the pure core.

This module imports no rclpy: ``SUITE`` is the node set that both ``orthoglide bringup``
(:mod:`orthoglide_ros.tools.suite`) and launch/orthoglide.launch.py start.
"""

# (executable, node name), in start-up order; shutdown runs upstream first, the recorder last.
SUITE: tuple[tuple[str, str], ...] = (
    ('recorder_node', 'recorder'),
    ('driver_node', 'driver'),
    ('guard_node', 'guard'),
    ('kinematics_node', 'kinematics'),
    ('trajectory_node', 'trajectory'),
)
