# Demo scene: Table VIII, first row only.
# Obstacles are the paper's points: unbounded vertical poles of radius 0 (ENU m).
name: demo
description: >-
  Default scene of the node graph: Table VIII (two poles making a local-minimum gap, goal (2, -2)
  next to them), New APF, one test from (0, 8).
altitude_m: 2.0
method: new
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}
  - {type: cylinder, center: [0.8, -0.8], radius: 0.0}
tests:
  - {id: 1, start: [0, 8], goal: [2, -2], paper_reached: true}  # Yellow
