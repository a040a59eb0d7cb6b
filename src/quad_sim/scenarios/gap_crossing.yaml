# Two groups of three vehicles cross through one 4 m gap in a wall (x = 0, gap |y| < 2),
# each group to the far side of the other (ENU m).
name: gap_crossing
description: >-
  Two groups of three vehicles cross through a 4 m gap in a 0.5 m thick wall at x = 0, west to
  east and east to west at once, each vehicle to the mirrored lane. Robust method.
altitude_m: 2.0
method: robust
time_limit_s: 60
obstacles:
  - {type: box, center: [0.0, 5.0, 3.0], size: [0.5, 6.0, 6.0]}
  - {type: box, center: [0.0, -5.0, 3.0], size: [0.5, 6.0, 6.0]}
tests:
  - id: 1
    vehicles:
      - {start: [-6, -2], goal: [6, 2]}
      - {start: [-6, 0], goal: [6, 0]}
      - {start: [-6, 2], goal: [6, -2]}
      - {start: [8, -2], goal: [-8, 2]}
      - {start: [8, 0], goal: [-8, 0]}
      - {start: [8, 2], goal: [-8, -2]}
