"""The operator panel: a web server that is a ROS client of the suite, and its page."""
