"""Part programs (RS-274 / G-code): the interpreter, its toolpath, the whole-program check and
the job runner. Pure: no rclpy."""
