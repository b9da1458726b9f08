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
      realtime_priority: 20           # SCHED_FIFO (0: normal); then IK
      marker_rate: 10.0            # Hz, machine_markers
      tool_state_decimation: 5     # tool_state / tool_twist at 500 / 5 = 100 Hz
      poll_period: 0.01            # s, joint_states drained (FK of every 5th message)
    guard:
      realtime_priority: 30           # SCHED_FIFO (0: normal); then the safety layer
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
      watchdog_timeout: 0.1        # s without references mid-motion -> stop (lead is 0.25 s; stalls of 50 ms happen)
      stale_tolerance: 0.01        # s: a chunk due longer ago than this is refused
      stop_sample_period: 0.001    # s
      status_period: 0.2           # s
    driver:
      realtime_priority: 40           # SCHED_FIFO (0: normal); servo first
      servo_period: 0.001          # s, the servo loop and simulation step
      publish_rate: 500.0          # Hz of joint_states (simulated time)
      slider_mass: [4.0, 4.0, 4.0]                # kg, slider + motor + half the legs
      platform_mass: 1.5           # kg, platform + tool + half the legs; reflected via J^T J
      viscous_friction: [20.0, 20.0, 20.0]        # N s/m
      coulomb_friction: [8.0, 8.0, 8.0]           # N
      force_limit: [600.0, 600.0, 600.0]          # N
      position_gain: 60.0          # 1/s
      velocity_gain: 400.0         # 1/s
      velocity_integral_gain: 40000.0  # 1/s^2
      velocity_feedforward: 1.0
      acceleration_feedforward: 1.0
      encoder_resolution: 1.0e-6   # m (1 um)
      measurement_noise: 0.0       # m, standard deviation (0: off)
      min_following_error: 0.0005  # m at rest (LinuxCNC MIN_FERROR)
      max_following_error: 0.005   # m at max actuator speed (LinuxCNC FERROR)
      force_saturation_timeout: 0.2  # s
      homing_speed: 0.05           # m/s
      quick_stop_deceleration: 25.0  # m/s^2 (>= limits.max_actuator_acceleration)
      soft_limit_margin: 0.002     # m beyond the workspace actuator range
      hard_limit_margin: 0.003     # m beyond the soft limits
      require_homing: true
      watchdog_timeout: 0.1        # s past the last sample (not at rest) before a quick stop
      initial_position_offset: [0.0, 0.0, 0.0]    # m from rho = L at start-up
      initial_encoder_error: [0.0, 0.0, 0.0]      # m, removed by homing
      fault_injection:             # all off by default
        stuck_axis: ''             # '', actuator_x, actuator_y or actuator_z
        encoder_dropout_axis: ''
        feedback_delay: 0.0        # s
        force_scale: 1.0
    recorder:
      topics: [setpoint, path, speed_scale, cartesian_reference, joint_reference, joint_command,
               joint_states, tool_state, tool_twist, machine_markers, trajectory_status,
               guard_status, driver_status, kinematics_status, program, mdi, program_status,
               program_job, /diagnostics]
      output: ''                   # '' = <directory>/<prefix>_<YYYYmmdd_HHMMSS>.mcap
      directory: bags
      prefix: orthoglide
      chunk_size: 1048576          # bytes (rosbag2's MCAP default is 768 KiB)
      chunk_interval: 1.0          # s: a killed recorder loses at most about this much
      compression_level: 1         # zstd
      queue_size: 100000           # messages
      subscription_depth: 1000     # messages, per topic
      niceness: 0                  # added to the nice value (5 delayed its log times by seconds under load: the checker then saw late chunks)
      discovery_period: 0.2        # s
      poll_period: 0.02            # s, subscriptions drained (log time = DDS receive time)
    foxglove:
      host: 127.0.0.1              # another address serves the live stream beyond this machine
      port: 8765
      topics: [setpoint, path, jog, speed_scale, cartesian_reference, joint_command, joint_states,
               tool_state, tool_twist, trajectory_status, guard_status, driver_status,
               kinematics_status, /diagnostics]
      scene_rate: 20.0             # Hz
      path_points: 5000            # per path
      discovery_period: 0.5        # s
    replay:
      bag: ''                      # required
      rate: 1.0
      loop: false
      topics: ''                   # space-separated; '' = all
      remap: ''                    # space-separated FROM:=TO; '' = none
      start_offset: 0.0            # s
      clock: false
      clock_rate: 100.0            # Hz
      start_paused: false
      restamp: true                # header stamps onto the live clock (false: as recorded)
      delay: 1.0                   # s
    check:
      limit_tolerance: 1.0e-3      # relative
      max_following_error: 0.002   # m
      max_contour_error: 0.0005    # m
      max_straightness_error: 1.0e-6  # m
      rest_speed: 1.0e-6           # m/s
      max_gap: 0.1                 # s
      min_joint_state_rate: 400.0  # Hz (the driver publishes at 500 Hz)
      late_chunk_tolerance: 0.0    # s
      max_latency: 0.5             # s
    trajectory:
      realtime_priority: 10           # SCHED_FIFO (0: normal); lowest of the chain, above user tools
      sample_period: 0.001         # s, 1 kHz reference
      chunk_duration: 0.02         # s per published chunk (20 samples)
      lead_time: 0.25              # s published ahead of the clock (5 Python nodes on 2 cores)
      stall_margin: 0.05           # s filled beyond the lead (timer stalls of ~50 ms measured)
      replan_delay: 0.2            # s from a command to the first re-planned sample (covers 4 Python hops and CPU bursts at a motion start)
      setpoint_interval: 0.1       # s between re-plans by setpoints (latest wins in between)
      exact_stop: false
      path_engine: true            # dense contours from rest: the path engine (docs/planning.md)
      feed_override: 1.0           # [0, 2], dynamic
      rapid_override: 1.0          # [0, 1], dynamic: G0 moves of a part program
      junction_tolerance: 1.0e-4   # m from the programmed path at merged vertices and corners
      max_path_segments: 10000
      jerk_tolerance: 0.05         # actuator jerk may exceed its limit by 5 % on a sample
      stamp_tolerance: 5.0         # s
      resync_tolerance: 1.0e-4     # m
      start_lead: 0.01             # s at least from a motion-from-rest's first (short) chunk to its first sample (more when the chain's round trips call for it: motion/lead.py)
      jog_timeout: 0.1             # s without a jog message -> jerk-limited stop (deadman)
      jog_lead: 0.15               # s a jog stream is published ahead (a new jog command acts within it; 0.06 starved the driver under load)
      jog_speed: 0.05              # m/s per Cartesian axis, largest jog speed
    program:
      g54: [0.0, 0.0, 0.0]         # m, program origin of G54 in orthoglide_base (the isotropic point)
      g55: [0.0, 0.0, 0.0]
      g56: [0.0, 0.0, 0.0]
      g57: [0.0, 0.0, 0.0]
      g58: [0.0, 0.0, 0.0]
      g59: [0.0, 0.0, 0.0]
      g28_position: [0.0, 0.0, 0.0]  # m, G28 goes here (the isotropic point, where homing ends)
      path_tolerance: 1.0e-4       # m from the programmed toolpath without G64 P
