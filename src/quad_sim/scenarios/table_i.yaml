# Paper Table I: rows exactly as printed (start, goal, line colour).
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: table_i
description: >-
  Khatib APF, two obstacles in line with the start and goal (paper Table I, Fig. 13). Each row
  has its own goal; the text says "five times" but the table prints six rows.
altitude_m: 2.0
method: khatib
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-6, 6], radius: 0.0}
  - {type: cylinder, center: [5, 5], radius: 0.0}
tests:
  - {id: 1, start: [-8, -8], goal: [10, 10], paper_reached: true}  # Green
  - {id: 2, start: [0, -5], goal: [-10, 10], paper_reached: true}  # Blue
  - {id: 3, start: [5, -8], goal: [-10, 10], paper_reached: true}  # Red
  - {id: 4, start: [8, -8], goal: [-10, 10], paper_reached: true}  # Purple
  - {id: 5, start: [8, 0], goal: [-10, 10], paper_reached: true}  # Cyan
  - {id: 6, start: [0, 8], goal: [-10, 10], paper_reached: true}  # Yellow
