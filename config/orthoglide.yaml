# orthoglide_ros machine description and node parameters (ROS 2 parameter file).
# Every key is described, with its unit and bounds, in orthoglide_ros/params.py;
# `orthoglide` tools and every node validate it and name the key of a bad value.
/**:
  ros__parameters:
    machine:
      leg_length: 0.31025          # L, m (the Orthoglide prototype, Chablat & Wenger)
      psi_min: 0.3333333333333333  # seed §3.3: 1/3 <= psi_i <= 3 over the workspace
      psi_max: 3.0
      frame_id: orthoglide_base
    limits:
      max_actuator_velocity: [1.2, 1.2, 1.2]        # m/s
      max_actuator_acceleration: [17.0, 17.0, 17.0]  # m/s^2
      max_actuator_jerk: [1000.0, 1000.0, 1000.0]    # m/s^3
      max_feed_velocity: 2.0        # m/s, Cartesian cap on top of the actuator limits
      max_feed_acceleration: 30.0   # m/s^2
      max_feed_jerk: 2000.0         # m/s^3
    kinematics:
      marker_rate: 10.0            # Hz, machine_markers
    guard:
      slow_psi_min: 0.5            # slow-down band (MoveIt Servo style lower threshold)
      slow_psi_max: 2.0
      slow_kappa: 5.0
      halt_kappa: 7.5              # the cube's worst kappa is 7.0 for psi in [1/3, 3]
      min_serial_margin: 0.2       # |eta_i| / L
      min_parallel_margin: 0.05    # |det A| / L^3 (the cube reaches 0.0999 at a corner)
      cube_tolerance: 1.0e-6       # m
      segment_check_step: 0.001    # m
      position_tolerance: 1.0e-4   # m beyond the workspace's actuator range
      rate_tolerance: 0.01         # 1 % slack on actuator velocity/acceleration limits
      min_speed_scale: 0.1         # floor of speed_scale in the slow-down band
      watchdog_timeout: 0.04       # s without references mid-motion -> stop (lead is 0.1 s)
      stale_tolerance: 0.01        # s: a chunk due longer ago than this is refused
      stop_sample_period: 0.001    # s
      status_period: 0.2           # s
