# The mutation bank (test/mutants.py, `make mutants`): one planted bug per entry, the
# rule it breaks and the tests that must fail on it. Every new safety rule adds one.
# `original` must occur exactly once in `file` (test_mutants.py checks it).
- id: sim-timer-ignores-rtf
  rule: pacing
  file: src/quad_sim/quad_sim/node.py
  original: period_s=self._resend_s if self._lockstep else self._period_s / rtf,
  replacement: period_s=self._resend_s if self._lockstep else self._period_s,
  tests:
  - test/test_faults.py::test_in_process_ticks_come_at_the_factor_and_wait_for_the_answer
  - test/test_faults.py::test_a_flight_at_twice_real_time_reaches_its_goal
  note: 'issue 28: the real-time timer ignores real_time_factor'
  timeout_s: 900
- id: sim-tick-never-waits
  rule: pacing
  file: src/quad_sim/quad_sim/node.py
  original: 'if self._pace.may_advance(time.monotonic_ns(), self._all_answered()):'
  replacement: 'if self._pace.may_advance(time.monotonic_ns(), True):'
  tests:
  - test/test_faults.py::test_in_process_ticks_come_at_the_factor_and_wait_for_the_answer
  - test/test_faults.py::test_a_slow_but_alive_controller_slows_the_flight_and_does_not_crash_it
  note: 'issue 28: the real-time tick never waits for the controller''s answer'
  timeout_s: 900
- id: points-planner-reads-markers
  rule: perception source
  file: src/apf_planner/apf_planner/perception.py
  original: |2
            return field, hard
  replacement: |2
            return _concat(markers, field), _concat(markers, hard)
  tests:
  - test/test_perception.py::test_points_only_reads_no_marker
  - test/test_graph_perception.py::test_an_obstacle_only_on_the_markers_is_flown_through_on_points_alone[points]
  note: 'issue 28: obstacles.source points also reads the true markers'
- id: runner-without-ground-filter
  rule: ground filter
  file: src/apf_experiments/apf_experiments/sim/stages.py
  original: |2
            ground_filter(apf, lanes.grounds[b], p, v)
  replacement: |2
            pass  # (no ground filter)
  tests:
  - test/test_ground.py::test_runner_point_and_6dof_never_fly_below_the_safe_height_when_sent_low
  note: 'issue 28: the ground filter removed from the lockstep runner (_plan_lanes)'
- id: swarm-paper-methods-without-neighbours
  rule: neighbour shares
  file: src/apf_experiments/apf_experiments/sim/stages.py
  original: v = command_with_neighbours(method, apf, p, goal, rows, vertices, nbrs)
  replacement: v = command_with_neighbours(method, apf, p, goal, rows, vertices, nbrs[:0])
  tests:
  - test/test_swarm_runner.py::test_a_paper_method_reacts_to_a_neighbour_it_would_fly_into_alone
  note: 'issue 28: paper methods get no neighbours in the swarm kernel'
- id: agent-collided-within-one-radius
  rule: collision and crash classification
  file: src/apf_experiments/apf_experiments/sim/swarm_runner.py
  original: agent = min_sep < 2.0 * setup.vehicle.vehicle_radius_m
  replacement: agent = min_sep < setup.vehicle.vehicle_radius_m
  tests:
  - test/test_swarm_runner.py::test_a_swarm_that_collides_is_flagged_within_twice_the_radius
  note: 'issue 28: agent_collided at < r instead of < 2r'
- id: tracker-skips-clusters-after-the-second
  rule: tracking
  file: src/apf_planner/apf_planner/core/local_map/tracker.py
  original: |2
                if (per[c] - 1) % sub[c] != 0:
  replacement: |2
                if c >= 2 or (per[c] - 1) % sub[c] != 0:
  tests:
  - test/test_map_tracking.py::test_every_cluster_is_tracked_not_only_the_first_ones
  note: 'issue 28: the tracker skips every cluster after the second'
- id: soak-counts-a-deadline-miss
  rule: soak verdict
  file: src/apf_experiments/apf_experiments/graph/soak.py
  original: '''controller_holds'': count_lines(ctrl_log, HOLD_LINE)}'
  replacement: '''controller_holds'': 1 + count_lines(ctrl_log, HOLD_LINE)}'
  tests:
  - test/test_soak.py::test_a_short_soak_reports_every_figure
  note: 'issue 28: a planted deadline miss (the soak test accepted exit 0 or 1)'
  timeout_s: 900
- id: dask-no-second-chance-for-a-lost-task
  rule: worker failure
  file: src/apf_experiments/apf_experiments/runs/distributed.py
  original: |2
                self._cluster = LocalCluster(
  replacement: |2
                import dask
                dask.config.set({'distributed.scheduler.allowed-failures': 0})
                self._cluster = LocalCluster(
  tests:
  - test/test_distributed.py::test_a_worker_that_dies_has_its_blocks_flown_again
  note: 'issue 28: a task lost with its worker is not flown again'
  timeout_s: 900
- id: goal-refusals-keyed-by-value
  rule: refusal log
  file: src/apf_planner/apf_planner/node.py
  original: self._refusals.refuse(topic, reason_key(reason), f'{what} refused
  replacement: self._refusals.refuse(topic, reason, f'{what} refused
  tests:
  - test/test_hostile.py::test_a_flood_of_invalid_input_is_refused_and_the_goal_is_reached
  note: 'issue 28: a refusal log chattier than a line a second per reason'
  timeout_s: 900
- id: throttle-period-shortened
  rule: refusal log
  file: src/apf_msgs_py/apf_msgs_py/throttled_log.py
  original: |
    PERIOD_S = 1.0
  replacement: |
    PERIOD_S = 0.3
  tests:
  - test/test_bounds.py::test_the_second_identical_refusal_within_a_second_is_suppressed_and_counted
- id: pace-gives-up-at-once
  rule: pacing
  file: src/quad_sim/quad_sim/core/pace.py
  original: 'if wall_ns - self._last_answer_ns >= self._wait_ns:'
  replacement: 'if wall_ns - self._last_answer_ns >= 0:'
  tests:
  - test/test_pace.py
- id: sim-advances-on-any-vehicles-answer
  rule: pacing
  file: src/quad_sim/quad_sim/node.py
  original: return all(v.answered for v in self.vehicles)
  replacement: return any(v.answered for v in self.vehicles)
  tests:
  - test/test_graph_swarm.py::test_a_real_time_swarm_waits_for_every_vehicle_and_times_out_each_alone
  note: real time and lockstep wait for every vehicle's answer
  timeout_s: 900
- id: esc-timeout-never-fires
  rule: ESC timeout
  file: src/quad_sim/quad_sim/node.py
  original: lost = node._t_ns - last >= node._esc_timeout_ns
  replacement: lost = node._t_ns - last >= 1000 * node._esc_timeout_ns
  tests:
  - test/test_faults.py::test_controller_killed_the_rotors_spin_down_and_the_vehicle_falls
  timeout_s: 900
- id: attribution-takes-two-answers-to-one-state
  rule: attribution of commands
  file: src/apf_msgs_py/apf_msgs_py/hot_path.py
  original: 'elif stamp_ns == self._stamp_ns and not repeated_ok:'
  replacement: 'elif False:'
  tests:
  - test/test_hot_path.py::test_command_attribution_follows_one_driver_and_finds_a_second_out
- id: attribution-acts-on-late-answers
  rule: attribution of commands
  file: src/apf_msgs_py/apf_msgs_py/hot_path.py
  original: if self.proven or (self._stamp_ns is not None and stamp_ns <= self._stamp_ns) or \
  replacement: if self.proven or (self._stamp_ns is not None and stamp_ns < self._stamp_ns - 10**12) or \
  tests:
  - test/test_hot_path.py::test_command_attribution_follows_one_driver_and_finds_a_second_out
- id: rotor-command-bound-lifted
  rule: bounds on every input
  file: src/apf_msgs_py/apf_msgs_py/conversions.py
  original: |2
            if w > bound:
  replacement: |2
            if w > 10.0 * bound:
  tests:
  - test/test_bounds.py::test_rotor_commands_saturate_within_the_bound_and_are_refused_beyond_it
- id: setpoint-speed-bound-lifted
  rule: bounds on every input
  file: src/apf_msgs_py/apf_msgs_py/conversions.py
  original: |2
        if speed > max_speed_m_s:
  replacement: |2
        if speed > 10.0 * max_speed_m_s:
  tests:
  - test/test_bounds.py::test_setpoints_beyond_the_bounds_are_refused
- id: goal-workspace-width-lifted
  rule: bounds on every input
  file: src/apf_planner/apf_planner/core/params.py
  original: 'if abs(float(value)) > self.half_width_m:'
  replacement: 'if abs(float(value)) > 10.0 * self.half_width_m:'
  tests:
  - test/test_bounds.py::test_a_goal_outside_the_workspace_is_refused_naming_field_value_and_bound
- id: goal-altitude-bound-lifted
  rule: bounds on every input
  file: src/apf_planner/apf_planner/core/params.py
  original: 'if float(goal[2]) > self.max_altitude_m:'
  replacement: 'if float(goal[2]) > 10.0 * self.max_altitude_m:'
  tests:
  - test/test_bounds.py::test_a_goal_outside_the_workspace_is_refused_naming_field_value_and_bound
- id: marker-centre-bound-lifted
  rule: bounds on every input
  file: src/apf_msgs_py/apf_msgs_py/obstacle_markers.py
  original: |2
        if distance > MAX_CENTRE_DISTANCE_M:
  replacement: |2
        if distance > 1000.0 * MAX_CENTRE_DISTANCE_M:
  tests:
  - test/test_bounds.py::test_absurd_markers_are_refused_naming_field_value_and_bound
- id: crash-speed-tenfold
  rule: collision and crash classification
  file: src/quad_sim/quad_sim/core/dynamics.py
  original: |2
                if impact > CRASH_SPEED_M_S:
  replacement: |2
                if impact > 10.0 * CRASH_SPEED_M_S:
  tests:
  - test/test_ground.py::test_a_drop_from_2_m_with_rotors_off_crashes_at_6_26_m_s
- id: collision-outranks-crash
  rule: collision and crash classification
  file: src/apf_msgs_py/apf_msgs_py/core/progress.py
  original: |2
        if crashed:
            return OUTCOME_CRASHED
        if collided:
            return OUTCOME_COLLIDED
  replacement: |2
        if collided:
            return OUTCOME_COLLIDED
        if crashed:
            return OUTCOME_CRASHED
  tests:
  - test/test_progress.py
- id: reached-without-the-hold
  rule: progress rule
  file: src/apf_msgs_py/apf_msgs_py/core/progress.py
  original: |2
            if t_s - mstate[M_HOLD] >= rule[PR_HOLD]:
  replacement: |2
            if True:
  tests:
  - test/test_progress.py
- id: stuck-window-doubled
  rule: progress rule
  file: src/apf_msgs_py/apf_msgs_py/core/progress.py
  original: |2
        if t_s - mstate[M_T_BEST] > rule[PR_STUCK_WINDOW]:
  replacement: |2
        if t_s - mstate[M_T_BEST] > 2.0 * rule[PR_STUCK_WINDOW]:
  tests:
  - test/test_progress.py
- id: braking-filter-without-the-safety-radius
  rule: braking filter
  file: src/apf_planner/apf_planner/core/robust.py
  original: c = nx * vx + ny * vy + nz * vz - _closing_limit(d - margin, a, tau)
  replacement: c = nx * vx + ny * vy + nz * vz - _closing_limit(d, a, tau)
  tests:
  - test/test_robust.py::test_filter_limits_closing_speed_and_keeps_the_tangent
  - test/test_robust.py::test_filter_inside_the_margin_moves_away
- id: braking-filter-ignores-obstacle-velocity
  rule: braking filter
  file: src/apf_planner/apf_planner/core/robust.py
  original: c = nx * vx + ny * vy + nz * vz - _closing_limit(d - margin, a, tau)
  replacement: c = -_closing_limit(d - margin, a, tau)
  tests:
  - test/test_robust.py::test_filter_accounts_for_obstacle_velocity
- id: braking-filter-skips-prism-walls
  rule: braking filter
  file: src/apf_planner/apf_planner/core/robust.py
  original: |2
            if not prism:
                continue
            start = int(rows[i, COL_VSTART])
  replacement: |2
            if True:
                continue
            start = int(rows[i, COL_VSTART])
  tests:
  - test/test_robust.py::test_filter_limits_every_wall_of_a_concave_prism
- id: ground-filter-without-the-safety-radius
  rule: ground filter
  file: src/apf_planner/apf_planner/core/robust.py
  original: limit = _closing_limit(p[2] - (ground_z + prm[P_SAFE]), prm[P_BRAKE], prm[P_RESPONSE])
  replacement: limit = _closing_limit(p[2] - ground_z, prm[P_BRAKE], prm[P_RESPONSE])
  tests:
  - test/test_ground.py
- id: neighbour-share-the-whole-room
  rule: neighbour shares
  file: src/apf_planner/apf_planner/core/robust.py
  original: w = _closing_limit(0.5 * h, prm[P_BRAKE], prm[P_RESPONSE])
  replacement: w = _closing_limit(h, prm[P_BRAKE], prm[P_RESPONSE])
  tests:
  - test/test_neighbours.py::test_each_vehicle_of_a_pair_answers_for_half_the_room
- id: right-hand-rule-keeps-left
  rule: right-hand rule
  file: src/apf_planner/apf_planner/core/robust.py
  original: |2
            v[1] += nx * k
  replacement: |2
            v[1] -= nx * k
  tests:
  - test/test_neighbours.py::test_head_on_pair_both_keep_right_mirror_exactly
- id: lidar-keeps-the-farthest-hit
  rule: LiDAR occlusion and range
  file: src/quad_sim/quad_sim/core/lidar.py
  original: |2
                    if t < ranges[k, j]:
                        ranges[k, j] = t
  replacement: |2
                    if t > ranges[k, j] or not math.isfinite(ranges[k, j]):
                        ranges[k, j] = t
  tests:
  - test/test_lidar.py::test_occlusion_hides_what_lies_behind
- id: lidar-without-max-range
  rule: LiDAR occlusion and range
  file: src/quad_sim/quad_sim/core/lidar.py
  original: ranges[k, j] = t if (t >= r_min and t <= r_max) else math.inf
  replacement: ranges[k, j] = t if t >= r_min else math.inf
  tests:
  - test/test_lidar.py::test_range_limits_and_point_obstacle_radius
  - test/test_lidar.py::test_ground_range_is_height_over_sine_of_depression
- id: map-never-clears
  rule: map clearing and decay
  file: src/apf_planner/apf_planner/core/local_map/beams.py
  original: 'and image[k, j] > r + mp[MP_CLEAR_MARGIN]):'
  replacement: 'and image[k, j] > r + 1000.0):'
  tests:
  - test/test_local_map.py::test_an_obstacle_that_goes_is_cleared_by_the_beams_that_now_pass
- id: map-never-decays
  rule: map clearing and decay
  file: src/apf_planner/apf_planner/core/local_map/beams.py
  original: alive = t - t_hit[i] <= mp[MP_DECAY] and r <= radius
  replacement: alive = r <= radius
  tests:
  - test/test_local_map.py::test_what_is_no_longer_seen_decays
- id: dask-results-in-arrival-order
  rule: Dask record order
  file: src/apf_experiments/apf_experiments/runs/distributed.py
  original: |2
                results[order[res.index]] = res
  replacement: |2
                results[sum(r is not None for r in results)] = res
  tests:
  - test/test_distributed.py::test_results_are_put_in_block_order_whatever_order_they_arrive
- id: world-key-without-the-source
  rule: cache key of generated worlds
  file: src/apf_experiments/apf_experiments/worlds/cache.py
  original: digest.update(name.encode() + b'\0' + Path(path).read_bytes() + b'\0')
  replacement: digest.update(name.encode() + b'\0')
  tests:
  - test/test_world_cache.py::test_the_key_changes_with_the_source_of_any_generator_module
- id: world-key-without-the-planner-gains
  rule: cache key of generated worlds
  file: src/apf_experiments/apf_experiments/worlds/cache.py
  original: repr((params or WorldParams(), apf or ApfParams()))
  replacement: repr((params or WorldParams(),))
  tests:
  - test/test_world_cache.py::test_the_key_holds_the_generators_source_and_parameters
