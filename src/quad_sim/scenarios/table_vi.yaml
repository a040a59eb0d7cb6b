# Paper Table VI: rows exactly as printed (start, goal, line colour).
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: table_vi
description: >-
  New APF, local minimum between two obstacles (paper Table VI, Fig. 18). All goals reached. Rows
  3 and 6 repeat (8, 0).
altitude_m: 2.0
method: new
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}
  - {type: cylinder, center: [0.8, -0.8], radius: 0.0}
tests:
  - {id: 1, start: [0, 8], goal: [5, 5], paper_reached: true}  # Yellow
  - {id: 2, start: [-8, 8], goal: [5, 5], paper_reached: true}  # Blue
  - {id: 3, start: [8, 0], goal: [5, 5], paper_reached: true}  # Purple
  - {id: 4, start: [-8, -8], goal: [5, 5], paper_reached: true}  # Green
  - {id: 5, start: [8, 8], goal: [5, 5], paper_reached: true}  # Red
  - {id: 6, start: [8, 0], goal: [5, 5], paper_reached: true}  # Cyan
