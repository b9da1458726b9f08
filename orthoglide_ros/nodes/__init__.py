"""Thin ROS 2 node shells: parameters, topics, services and timers around the pure core.

This module imports no rclpy: ``SUITE`` is the node set that both ``orthoglide bringup``
(:mod:`orthoglide_ros.tools.suite`) and launch/orthoglide.launch.py start.

It runs before a node module imports numpy, so it sets numpy's BLAS to one thread for the
node processes (and the processes a launcher importing it starts): OpenBLAS's worker threads
exist before ``set_realtime_priority`` and so run one SCHED_FIFO priority above the node's
Python thread; after a threaded product (the path fit's, for paths over ~2,400 vertices) a
worker spins for work at that priority for ~0.1 s, a core taken from every other node
(measured: 0.16 s of CPU per 100,000-segment path). A value the user set is kept.
"""
import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

# (executable, node name), in start-up order; shutdown runs upstream first, the recorder last.
SUITE: tuple[tuple[str, str], ...] = (
    ('recorder_node', 'recorder'),
    ('driver_node', 'driver'),
    ('guard_node', 'guard'),
    ('kinematics_node', 'kinematics'),
    ('trajectory_node', 'trajectory'),
)
