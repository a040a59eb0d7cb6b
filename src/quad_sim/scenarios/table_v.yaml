# Paper Table V: rows exactly as printed (start, goal, line colour).
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: table_v
description: >-
  APF with virtual force, goal near an obstacle, GNRON (paper Table V, Fig. 17). No test reaches
  the goal. Rows 2 and 6 repeat (8, 0).
altitude_m: 2.0
method: virtual
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [0, 0], radius: 0.0}
tests:
  - {id: 1, start: [-8, -8], goal: [2, 2], paper_reached: false}  # Green
  - {id: 2, start: [8, 0], goal: [2, 2], paper_reached: false}  # Purple
  - {id: 3, start: [-8, 8], goal: [2, 2], paper_reached: false}  # Blue
  - {id: 4, start: [0, 8], goal: [2, 2], paper_reached: false}  # Yellow
  - {id: 5, start: [8, 8], goal: [2, 2], paper_reached: false}  # Red
  - {id: 6, start: [8, 0], goal: [2, 2], paper_reached: false}  # Cyan
