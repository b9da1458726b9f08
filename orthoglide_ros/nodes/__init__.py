"""Thin ROS 2 node shells: parameters, topics, services and timers around the pure core."""
