# Paper Table IV: rows exactly as printed (start, goal, line colour).
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: table_iv
description: >-
  APF with virtual force, local minimum between two obstacles (paper Table IV, Fig. 16). All
  goals reached (text). Rows 4-6 are printed without a number; rows 5 and 6 repeat (8, 0).
altitude_m: 2.0
method: virtual
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}
  - {type: cylinder, center: [0.8, -0.8], radius: 0.0}
tests:
  - {id: 1, start: [8, 8], goal: [4, 4], paper_reached: true}  # Red
  - {id: 2, start: [0, 8], goal: [4, 4], paper_reached: true}  # Yellow
  - {id: 3, start: [-8, 8], goal: [4, 4], paper_reached: true}  # Blue
  - {id: 4, start: [-8, -8], goal: [4, 4], paper_reached: true}  # Green
  - {id: 5, start: [8, 0], goal: [4, 4], paper_reached: true}  # Purple
  - {id: 6, start: [8, 0], goal: [4, 4], paper_reached: true}  # Cyan
