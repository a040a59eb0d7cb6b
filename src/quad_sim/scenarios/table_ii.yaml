# Paper Table II: rows exactly as printed (start, goal, line colour).
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: table_ii
description: >-
  Khatib APF, local minimum between two obstacles (paper Table II, Fig. 14). paper_reached as
  printed; row 1 ("No" from (8, 8)) contradicts the geometry: the straight path to (-4, 4) stays
  more than 4 m from both obstacles, and the text names the second test as the failure (docs/design.md
  §6). Rows 3 and 4 repeat (-8, -8).
altitude_m: 2.0
method: khatib
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}
  - {type: cylinder, center: [0.8, 0.8], radius: 0.0}
tests:
  - {id: 1, start: [8, 8], goal: [-4, 4], paper_reached: false}  # Red
  - {id: 2, start: [0, 8], goal: [-4, 4], paper_reached: true}  # Yellow
  - {id: 3, start: [-8, -8], goal: [-4, 4], paper_reached: true}  # Blue
  - {id: 4, start: [-8, -8], goal: [-4, 4], paper_reached: true}  # Green
  - {id: 5, start: [8, -8], goal: [-4, 4], paper_reached: true}  # Purple
  - {id: 6, start: [8, 0], goal: [-4, 4], paper_reached: true}  # Cyan
