# Default parameters of the simulator. Pass with --params-file.
quad_sim:
  ros__parameters:
    autostart: true                    # configure and activate at start (false: the launcher does)
    scenario: demo                     # built-in name (demo, table_i..table_viii) or a YAML path
    test_id: 0                         # which test of the scenario gives the start (0: first)
    start_position: [0.0]              # [x, y, z] overrides the scenario's start; [0.0]: unused
    start_yaw_rad: 0.0
    physics_dt_s: 0.001                # RK4 step
    odom_rate_hz: 250.0                # odometry rate = controller rate
    real_time_factor: 1.0              # real-time mode: simulated s per wall s
    lockstep: false                    # fast mode: step when the controller has answered
    lockstep_resend_s: 0.05
    lockstep_min_subscribers: 1        # lockstep: time starts when this many listen to odom
    obstacle_rate_hz: 10.0             # republish rate while obstacles move
    clock_rate_hz: 50.0                # /clock with every 5th odometry; nodes time by odometry
    esc_timeout_s: 0.1                 # real time: rotors to 0 after this long without a command
    real_time_answer_wait_s: 0.5       # real time: wall s a tick waits for the controller
    lidar_enabled: false               # simulate the LiDAR and publish points (PointCloud2)
    motor_time_constant_s: 0.0
    lidar:                             # simulated LiDAR (with lidar_enabled): Ouster OS0-32
      rate_hz: 10.0                    # scan rate, Hz of simulated time (OS0: 10 or 20)
      channels: 32                     # number of channels (beams stacked vertically)
      vertical_min_deg: -45.0          # elevation of the lowest channel, deg
      vertical_max_deg: 45.0           # elevation of the highest channel, deg
      columns: 1024                    # azimuth steps per scan (1024: 0.35 deg)
      horizontal_min_deg: -180.0       # azimuth of the first column, deg
      horizontal_fov_deg: 360.0        # horizontal field of view, deg
      min_range_m: 0.5                 # returns nearer than this are dropped, m
      max_range_m: 50.0                # no return beyond this range, m
      range_noise_m: 0.03              # range noise, one standard deviation, m
      point_obstacle_radius_m: 0.1     # radius the sensor gives the paper's radius-0 point ...
      seed: 0                          # seed of the range noise
