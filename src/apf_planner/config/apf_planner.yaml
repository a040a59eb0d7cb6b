# Default parameters of the APF planner (DESIGN.md section 3: one gain set per method with which
# the paper's qualitative claims hold on its scenes). Pass with --params-file.
apf_planner:
  ros__parameters:
    method: new                        # khatib | virtual | virtual_printed | new | robust
    plan_rate_hz: 50.0
    apf:
      attractive_gain_1_s: 1.0         # k_a
      influence_radius_m: 4.0          # r_O, within [2.83, 4.53] for the paper's scenes
      max_speed_m_s: 2.0               # v_max
      khatib_repulsive_gain_m4_s: 15.0 # k_r of khatib / virtual / virtual_printed
      virtual_gain_m3_s: 1.0           # k_v
      new_repulsive_gain_m2_s: 0.25    # k_r of new / robust
      min_distance_m: 0.01             # lower clamp of the obstacle distance
    progress:
      goal_tolerance_m: 0.1
      speed_tolerance_m_s: 0.1
      hold_s: 1.0
      stuck_window_s: 5.0
      stuck_progress_m: 0.05
