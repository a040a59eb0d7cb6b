# Default parameters of the cascaded controller (docs/design.md §5) and its vehicle model
# (Corke's quadrotor, as simulated). Pass with --params-file.
quad_controller:
  ros__parameters:
    autostart: true                    # configure and activate at start (false: the launcher does)
    setpoint_timeout_s: 0.5            # hold position when setpoints stop for this long
    lockstep_setpoint_period_s: 0.0    # lockstep: wait for the planner every period (0: off)
    odom_timeout_s: 0.5                # wall s without odometry: stale (said once)
    gains:
      velocity_gain_1_s: 2.0           # K_v
      max_accel_m_s2: 4.0
      max_vertical_accel_m_s2: 4.0
      max_tilt_rad: 0.5235987755982988 # 30 degrees
      attitude_natural_freq_rad_s: 12.0
      attitude_damping: 0.8
      yaw_natural_freq_rad_s: 4.0
      yaw_damping: 1.0
      position_gain_1_s: 2.0
      hold_max_speed_m_s: 1.0
      min_thrust_accel_m_s2: 1.0
      max_angular_accel_rad_s2: 20.0
    vehicle:
      mass_kg: 4.0
      inertia_xx_kg_m2: 0.082
      inertia_yy_kg_m2: 0.082
      inertia_zz_kg_m2: 0.149
      arm_length_m: 0.315
      thrust_coeff_n_s2: 1.323e-5
      drag_torque_coeff_n_m_s2: 1.070e-7
      max_rotor_speed_rad_s: 1000.0
      min_rotor_speed_rad_s: 0.0
      gravity_m_s2: 9.81
