"""Tools on top of the nodes (rclpy allowed): the suite as processes, child processes, demo jobs."""
